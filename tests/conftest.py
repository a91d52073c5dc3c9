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


# How `make test` shares the suite between its two workers (pytest -n 2 --dist loadgroup
# --no-loadscope-reorder): each file is one unit of work, so its module fixtures (the fault
# tests' reference store, the CLI's doc session, the figures' runs) are computed once. Files
# that lean on the same expensive per-process cache would be listed here as one unit; none
# does since the continuum transition takes about 1.5 s.
SHARED_UNITS: dict[str, str] = {}
# The longest units are handed out first, so that the last unit to start is a short one and
# neither worker is left running a long file alone at the end. Listed by measured duration;
# files not listed follow in collection order.
LONGEST_FIRST = ["tests/integration/test_wheels.py", "tests/integration/test_faults.py",
                 "tests/integration/test_environment.py", "tests/integration/test_hangup.py",
                 "tests/integration/test_damaged_tables.py", "tests/integration/test_store_damage.py",
                 "tests/integration/test_output_paths.py", "tests/unit/test_checkpoints.py",
                 "tests/integration/test_validation.py", "tests/integration/test_plugins.py",
                 "tests/integration/test_cli.py", "tests/integration/test_docs.py",
                 "tests/integration/test_walkthrough.py",
                 "tests/unit/test_incremental.py", "tests/integration/test_benchmarks.py",
                 "tests/integration/test_dynamics.py", "tests/integration/test_figures.py",
                 "tests/integration/test_sweep.py", "tests/unit/test_engines.py",
                 "tests/unit/test_band_rule.py", "tests/unit/test_continuum.py",
                 "tests/integration/test_conformance_corpus.py", "tests/unit/test_observables.py",
                 "tests/integration/test_store_cli.py", "tests/unit/test_extremes.py",
                 "tests/unit/test_hostile.py"]


def _unit(item) -> str:
    path = item.nodeid.split("::")[0]
    return SHARED_UNITS.get(path, path)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    for item in items:
        item.add_marker(pytest.mark.xdist_group(_unit(item)))
    rank = {u: i for i, u in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda it: rank.get(_unit(it), len(rank)))   # stable: a file keeps its order


def pytest_addoption(parser):
    parser.addoption("--full", action="store_true", default=False,
                     help="run slow tests at full size instead of their quick form")


@pytest.fixture(scope="session")
def full(request) -> bool:
    """True when slow tests should run at full size."""
    return bool(request.config.getoption("--full") or os.environ.get("SHEARZONE_FULL"))


@pytest.fixture(scope="session", autouse=True)
def package_engines_under_test():
    """The package's tests test the package's engines: an installed plugin is tested only
    when SHEARZONE_TEST_ENGINE names it (tests/integration/test_plugins.py turns it on)."""
    from shearzone_graph.engines import package_engines_only

    before = package_engines_only(True)
    yield
    package_engines_only(before)


@pytest.fixture
def rng():
    return np.random.default_rng(20070101)
