"""The Simulation API at its edges: ``result(min_burn_in=...)`` takes a count of bands that
leaves a band (the package's one integer rule), and a deep copy of a simulation is a run of
its own that goes on to the same bands as the original.

(The options a resumed run is asked for are tests/unit/test_checkpoints.py's.)
"""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from shearzone_graph import Scene
from shearzone_graph.dynamics import Simulation

SCENE = Scene(split_radius=6, fill_height=3)
SEED = 3


# --- Simulation.result(min_burn_in) -------------------------------------------------------------
@pytest.fixture(scope="module")
def ran():
    sim = Simulation(SCENE, rng=SEED)
    sim.run(20, progress=False)
    return sim


@pytest.mark.parametrize("value", [True, False, 2.5, -5, -1, math.nan, math.inf, "3", None,
                                   [3], np.float64(2.5)])
def test_min_burn_in_is_a_non_negative_integer(ran, value):
    with pytest.raises(ValueError) as exc:
        ran.result(min_burn_in=value)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith("min_burn_in must be"), msg
    assert repr(value) in msg or str(value) in msg, msg


@pytest.mark.parametrize("value", [20, 21, 10**6, 10**30])
def test_a_burn_in_of_the_whole_run_is_refused_saying_so(ran, value):
    with pytest.raises(ValueError) as exc:
        ran.result(min_burn_in=value)
    msg = str(exc.value)
    assert "\n" not in msg and "leaves none of the 20 bands run" in msg and "at most 19" in msg


def test_min_burn_in_takes_what_leaves_a_band_and_integral_floats(ran):
    assert ran.result(min_burn_in=19).burn_in == 19
    a, b = ran.result(min_burn_in=5), ran.result(min_burn_in=5.0)
    assert a.burn_in == b.burn_in >= 5 and np.array_equal(a.omega, b.omega)
    assert ran.result(min_burn_in=np.int64(3)).burn_in >= 3


# --- copy.deepcopy ------------------------------------------------------------------------------
@pytest.mark.parametrize("engine,paths", [("scipy", "free"), ("networkx", "free"),
                                          ("incremental", "free"), ("dag", "directed"),
                                          ("dag-numba", "directed")])
def test_a_deep_copy_runs_on_to_the_same_bands_as_the_original(engine, paths):
    from shearzone_graph.engines import EngineUnavailable

    scene = SCENE.replace(paths=paths)
    try:
        sim = Simulation(scene, engine=engine, rng=SEED)
    except EngineUnavailable as exc:   # pragma: no cover - numba missing
        pytest.skip(f"engine {engine} is not available here ({exc}); install numba")
    sim.run(6, progress=False)
    twin = copy.deepcopy(sim)
    twin.run(9, progress=False)           # the copy first: the original must not notice
    sim.run(9, progress=False)
    straight = Simulation(scene, engine=engine, rng=SEED)
    straight.run(15, progress=False)
    for other in (twin, straight):
        assert other.series == sim.series
        assert np.array_equal(other.xi, sim.xi)
        assert np.array_equal(other.graph.weight, sim.graph.weight)
    a, b = twin.result(), straight.result()
    assert np.array_equal(a.omega, b.omega) and np.array_equal(a.occurrence, b.occurrence)
    assert np.array_equal(a.costs, b.costs) and a.m == b.m
    assert twin.graph.weight is not sim.graph.weight and twin.xi is not sim.xi
