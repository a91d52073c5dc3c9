"""Memory estimates: exact lattice counts, the refusal message, and the estimate against allocations."""

import tracemalloc

import numpy as np
import pytest

from shearzone_graph import Scene, strength_field
from shearzone_graph.graph import RadialCutGraph, _topology
from shearzone_graph.sizing import (GiB, estimate, lattice_counts, machine_memory,
                                    refuse_if_too_large)


@pytest.mark.parametrize("paths", ["free", "directed"])
@pytest.mark.parametrize("stencil", [8, 16])
@pytest.mark.parametrize("R_s,H", [(1, 1), (5, 1), (5, 2), (7, 4), (3, 9)])
def test_lattice_counts_are_exact(paths, stencil, R_s, H):
    s = Scene(R_s, H, paths=paths, stencil=stencil)
    g = RadialCutGraph(s, np.ones(s.shape))
    assert lattice_counts(s) == (s.n_sites, g.n_arcs)


def test_refusal_is_one_line_naming_the_scene():
    s = Scene(300, 200)
    need = estimate(s, "scipy", dynamics=False).total
    refuse_if_too_large(s, limit=need)          # exactly enough: accepted
    with pytest.raises(ValueError) as e:
        refuse_if_too_large(s, limit=need - 1)
    msg = str(e.value)
    assert "\n" not in msg and "split_radius=300, fill_height=200" in msg
    # a byte short: the two sizes are told apart (they read "28 MiB ... 28 MiB" in MiB)
    assert f"needs about {need:,} bytes" in msg and f"than the {need - 1:,} bytes allowed" in msg
    assert "(the limit asked for)" in msg
    assert machine_memory() > GiB


def test_estimate_covers_what_the_graph_allocates():
    """tracemalloc sees numpy's allocations: the topology, weights and strengths."""
    s = Scene(150, 100, stencil=16)
    u = strength_field(s, 0)
    warm = Scene(4, 3, stencil=16)               # imports and compiled kernels outside the count
    RadialCutGraph(warm, strength_field(warm, 0)).update([5], [1.0])
    _topology.cache_clear()
    tracemalloc.start()
    try:
        g = RadialCutGraph(s, u)
        g.update(np.arange(10), np.ones(10))      # builds the in-arc index
        current, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    e = estimate(s, "scipy", dynamics=False)
    steady = e.parts["topology"] + e.parts["graph"]
    assert 0.8 * current <= steady <= 1.5 * current, (current, steady)
    assert peak <= steady + e.parts["build"] + 8 * e.n_arcs, (peak, e.parts)


def test_estimate_grows_with_engine_and_dynamics():
    s = Scene(600, 450)
    one = {e: estimate(s, e, dynamics=False).total for e in ("scipy", "incremental")}
    assert one["incremental"] > one["scipy"]
    assert estimate(s, "scipy").total > one["scipy"]
    assert estimate(s.replace(paths="directed"), "dag-numba").total < estimate(s, "scipy").total
    with pytest.raises(ValueError, match="engine must be one of"):
        estimate(s, "nope")


@pytest.mark.parametrize("R_s,H,bands", [(30, 22, 1000), (30, 22, 5000), (60, 44, 3000),
                                         (120, 88, 600)])
def test_estimate_bounds_a_run_at_the_transition(R_s, H, bands):
    """alpha = 0, H/R_s = 0.733: what a whole run allocates, its analysis included, stays
    below the estimate for that run (the process's own start-up memory is counted apart)."""
    from shearzone_graph import Simulation
    from shearzone_graph.engines import get_engine
    from shearzone_graph.sizing import RUNTIME_BYTES

    s = Scene(R_s, H, disorder=0.0)
    engine = "incremental" if get_engine("incremental").unsupported(s) is None else "scipy"
    warm = Scene(8, 6, disorder=0.0)
    w = Simulation(warm, engine=engine, rng=0)
    w.run(50, progress=False)
    w.result()
    _topology.cache_clear()
    tracemalloc.start()
    try:
        sim = Simulation(s, engine=engine, rng=3)
        sim.run(bands, progress=False)
        sim.result()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    e = estimate(s, engine, bands=bands)
    assert peak <= e.total, (peak, e.parts)
    assert estimate(s, engine, bands=bands, runtime=True).total == e.total + RUNTIME_BYTES
