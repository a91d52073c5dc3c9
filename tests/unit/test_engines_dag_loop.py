"""dag-numba in the band loop: costs to the targets kept and updated per refresh, exactly."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from shearzone_graph import RadialCutGraph, Scene, Simulation, strength_field
from shearzone_graph.engines.dag_numba import NumbaDagEngine, _kernels
from shearzone_graph.testing import check_graph_band, scenes_and_fields

pytest.importorskip("numba", reason="numba is not installed (optional extra 'fast')")


def full_backward(graph):
    """The whole cost-to-go field by one backward sweep (what the updates must equal)."""
    sc = graph.scene
    eng = NumbaDagEngine()
    eng._prepare(graph)
    R = np.empty(graph.n_nodes)
    succ = np.empty(graph.n_nodes, dtype=eng._ptr.dtype)
    _kernels().backward(sc.split_radius, sc.fill_height + 1, graph.sink, eng._ptr, eng._head,
                        graph.weight, R, succ)
    return R


@pytest.mark.parametrize("rule, stencil, alpha", [("midpoint", 8, 0.5), ("arrival", 16, 0.43),
                                                  ("midpoint", 16, 0.0), ("arrival", 8, 1.0)])
def test_loop_bands_equal_the_oracles_and_the_field_stays_exact(rule, stencil, alpha):
    scene = Scene(split_radius=40, fill_height=30, disorder=alpha, paths="directed",
                  cost_rule=rule, stencil=stencil)
    fast = Simulation(scene, engine="dag-numba", rng=4)
    ref = Simulation(scene, engine="scipy", rng=4)
    modes = []
    for i in range(120):
        a, b = fast.step(), ref.step()
        assert np.array_equal(a.sites, b.sites) and a.cost == b.cost, i
        assert a.tied_ends == b.tied_ends
        modes.append(fast.engine.stats["mode"])
        if modes[-1] == "incremental" and i % 15 == 0:
            # the kept field was that of the graph before this band's refresh; the next
            # solve brings it up to date, and it must equal a full backward sweep bit for bit
            fast.engine.compute(fast.graph)
            np.testing.assert_array_equal(fast.engine._rev[3], full_backward(fast.graph))
            fast.engine.notify(np.zeros(0, dtype=np.int64))
    assert modes[0] == "forward" and modes[1] == "backward"
    assert modes[2:].count("incremental") == len(modes) - 2
    res_fast, res_ref = fast.result(), ref.result()
    np.testing.assert_array_equal(res_fast.omega, res_ref.omega)


def test_one_shot_and_unnotified_changes_are_full_forward_sweeps():
    scene = Scene(split_radius=20, fill_height=15, disorder=0.3, paths="directed")
    rng = np.random.default_rng(2)
    g = RadialCutGraph(scene, strength_field(scene, rng))
    eng = NumbaDagEngine()
    check_graph_band(g, eng.solve(g))
    assert eng.stats["mode"] == "forward"
    nodes = rng.integers(0, scene.n_sites, 30)
    eng.notify(g.update(nodes, scene.u_max().ravel()[nodes] * rng.random(30)))
    check_graph_band(g, eng.solve(g))
    assert eng.stats["mode"] == "backward"
    nodes = rng.integers(0, scene.n_sites, 30)
    g.update(nodes, scene.u_max().ravel()[nodes] * rng.random(30))      # no notify
    b = eng.solve(g)
    assert eng.stats["mode"] == "forward"
    check_graph_band(g, b)
    nodes = rng.integers(0, scene.n_sites, 30)
    eng.notify(g.update(nodes, scene.u_max().ravel()[nodes] * rng.random(30)))
    check_graph_band(g, eng.solve(g))
    assert eng.stats["mode"] == "backward"        # the kept field was stale: rebuilt
    eng.notify([g.n_arcs + 3])
    with pytest.raises(ValueError, match="out of range"):
        eng.solve(g)
    check_graph_band(g, eng.solve(g))
    g2 = RadialCutGraph(scene, strength_field(scene, rng))
    eng.notify(np.arange(5))                      # about another graph: ignored
    check_graph_band(g2, eng.solve(g2))
    assert eng.stats["mode"] == "forward"


@settings(max_examples=40, deadline=None)
@given(case=scenes_and_fields(paths="directed", max_radius=7, max_height=6), data=st.data())
def test_updates_with_zeros_and_ties_hypothesis(case, data):
    """Arbitrary refreshes, with zero strengths and exact ties: bands and costs stay exact."""
    scene, u = case
    graph = RadialCutGraph(scene, u)
    eng = NumbaDagEngine()
    for _ in range(5):
        b = eng.solve(graph)
        check_graph_band(graph, b)
        if eng.stats["mode"] == "incremental":
            np.testing.assert_array_equal(eng._rev[3], full_backward(graph))
        n = data.draw(st.integers(1, scene.n_sites))
        nodes = np.array(data.draw(st.lists(st.integers(0, scene.n_sites - 1),
                                            min_size=n, max_size=n, unique=True)))
        scale = data.draw(st.sampled_from([0.0, 1.0, 1e3]))
        vals = np.array(data.draw(st.lists(st.integers(0, 3), min_size=n, max_size=n)),
                        dtype=float) * scale
        eng.notify(graph.update(nodes, vals))
