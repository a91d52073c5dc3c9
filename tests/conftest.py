"""Test configuration.

Tests marked ``slow`` (statistical and large-lattice checks) run by default in
a bounded *quick* form, sized to keep the whole suite within minutes; pass
``--full`` (or set ``SHEARZONE_FULL=1``) to run them at full size. Deselect
them entirely with ``-m "not slow"``.
"""

import os

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("ci", max_examples=100, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=100, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("ci" if os.environ.get("CI") else "dev")


def pytest_addoption(parser):
    parser.addoption("--full", action="store_true", default=False,
                     help="run slow tests at full size instead of their quick form")


@pytest.fixture(scope="session")
def full(request) -> bool:
    """True when slow tests should run at full size."""
    return bool(request.config.getoption("--full") or os.environ.get("SHEARZONE_FULL"))


@pytest.fixture
def rng():
    return np.random.default_rng(20070101)
