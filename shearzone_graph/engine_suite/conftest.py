"""Configuration of the shipped engine suite (``pytest --pyargs shearzone_graph.engine_suite``).

The checkout's own ``tests/conftest.py`` does the same for ``make test``: without
``SHEARZONE_TEST_ENGINE``, the package's engines are tested, whatever plugins are installed.
"""

import os

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("shearzone-engine-suite", max_examples=100, deadline=None,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("shearzone-engine-suite")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: large-lattice checks; run in a bounded quick "
                                       "form, in full with SHEARZONE_FULL=1")


@pytest.fixture(scope="session", autouse=True)
def package_engines_under_test():
    """The package's engines only, unless SHEARZONE_TEST_ENGINE names one."""
    from shearzone_graph.engines import package_engines_only

    before = package_engines_only(True)
    yield
    package_engines_only(before)


@pytest.fixture(scope="session")
def full(request) -> bool:
    """True when slow tests should run at full size (``--full`` of a checkout, SHEARZONE_FULL)."""
    try:
        flag = request.config.getoption("--full")
    except ValueError:
        flag = False
    return bool(flag or os.environ.get("SHEARZONE_FULL"))
