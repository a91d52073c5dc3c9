"""The compiled engines against the oracle: ``incremental`` (free and directed) and ``dag-numba``.

Both need numba (the ``fast`` extra); without it these tests skip, saying so,
except the one that checks the engines refuse to run and say why.
"""

import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

import shearzone_graph.engines.incremental as inc_mod
from shearzone_graph import (EngineUnavailable, RadialCutGraph, Scene, available_engines, get_engine,
                             minimal_band, strength_field)
from shearzone_graph.engines.scipy_engine import ScipyEngine
from shearzone_graph.dynamics import refresh_sites
from shearzone_graph.engines.incremental import IncrementalEngine
from shearzone_graph.engines.dag_numba import NumbaDagEngine
from shearzone_graph.testing import check_band, check_graph_band, conformance, random_cases, scenes_and_fields

NO_NUMBA = "numba is not installed (optional extra 'fast'): compiled engines not tested"


@pytest.fixture
def nb():
    return pytest.importorskip("numba", reason=NO_NUMBA)


VARIANTS = [(p, c, s) for p in ("free", "directed") for c in ("midpoint", "arrival")
            for s in (8, 16)]


def test_unavailable_without_numba(monkeypatch):
    monkeypatch.setitem(sys.modules, "numba", None)   # as if it were not installed
    s = Scene(split_radius=4, fill_height=3)
    g = RadialCutGraph(s, strength_field(s, 0))
    for eng in (IncrementalEngine(), NumbaDagEngine()):
        why = eng.unsupported(s.replace(paths="directed"))
        assert why and "numba" in why
        with pytest.raises(EngineUnavailable, match="numba"):
            eng.solve(g if eng.name == "incremental" else
                      RadialCutGraph(s.replace(paths="directed"),
                                     strength_field(s.replace(paths="directed"), 0)))


def test_registered(nb):
    assert {"incremental", "dag-numba"} <= set(available_engines())
    assert isinstance(get_engine("incremental"), IncrementalEngine)
    assert NumbaDagEngine().unsupported(Scene(split_radius=4, fill_height=3)) is not None


# --- conformance kit -------------------------------------------------------------
@pytest.mark.parametrize("paths,rule,stencil", VARIANTS)
def test_conformance_variants(nb, paths, rule, stencil):
    cases = random_cases(n=25, rng=VARIANTS.index((paths, rule, stencil)), max_radius=14,
                         max_height=12, paths=paths, cost_rule=rule, stencil=stencil)
    engines = ["incremental"] + (["dag-numba"] if paths == "directed" else [])
    for e in engines:
        rep = conformance(e, cases)
        assert rep.ok, (e, rep.failures[:3])


def test_conformance_random_mix(nb):
    cases = random_cases(n=80, rng=7)
    rep = conformance("incremental", cases)
    assert rep.ok, rep.failures[:3]
    rep = conformance("dag-numba", [c for c in cases if c[0].paths == "directed"])
    assert rep.ok and rep.n_cases > 10, rep.failures[:3]


@settings(max_examples=60, deadline=None)
@given(case=scenes_and_fields())
def test_conformance_hypothesis(case):
    pytest.importorskip("numba", reason=NO_NUMBA)
    scene, u = case
    want = minimal_band(scene, u, "scipy")
    names = ["incremental"] + (["dag-numba"] if scene.paths == "directed" else [])
    for name in names:
        check_band(scene, u, minimal_band(scene, u, name), reference=want)


# --- consecutive bands with refresh ------------------------------------------------
def nn_nodes(scene, band):
    """Band sites and their 4-neighbours (the nn refresh), as node numbers."""
    return refresh_sites(scene.replace(refresh="nn"), band.sites)


def check_partial_field(eng, what=""):
    """The kept field without completing it: exact below ``exact_bound()``, upper bounds above.

    The bound is above the band's cost (the propagation stops only past it), so the
    band and every site the band rule looks at lie in the exact part.
    """
    want = eng.reference_cost_to_go()
    got = eng.D.copy()              # the engine's own array: cost_to_go() would complete it
    bound = eng.exact_bound()
    source = eng._graph.source
    assert bound > got[source] or bound == np.inf, what
    exact = got < bound
    np.testing.assert_allclose(got[exact], want[exact], rtol=1e-12, atol=0,
                               err_msg=f"exact part of the cost-to-go, {what}")
    above = ~exact & np.isfinite(want)
    assert np.all(got[above] >= want[above] * (1 - 1e-12)), f"not an upper bound, {what}"
    return int(above.sum())


def run_side_by_side(scene, n_bands, seed, full_field_every=0):
    """Bands of the incremental engine vs fresh oracle solves; the modes used."""
    rng = np.random.default_rng(seed)
    graph = RadialCutGraph(scene, strength_field(scene, rng))
    eng, oracle = IncrementalEngine(), ScipyEngine()
    u_max = scene.u_max().ravel()
    a = scene.disorder
    modes, fractions = [], []
    for i in range(n_bands):
        band = eng.solve(graph)
        check_band(scene, graph.strength, band, reference=oracle.solve(graph))
        if full_field_every and i % full_field_every == 0:
            check_partial_field(eng, f"band {i}")
            np.testing.assert_allclose(eng.cost_to_go(), eng.reference_cost_to_go(),
                                       rtol=1e-12, atol=0, err_msg=f"cost-to-go, band {i}")
        modes.append(eng.stats["mode"])
        fractions.append(eng.stats["settled"] / eng.stats["n_nodes"])
        nodes = nn_nodes(scene, band)
        vals = u_max[nodes] * (a + (1 - a) * rng.random(nodes.size))
        pos = graph.update(nodes, vals)
        eng.notify(pos)
    return modes, fractions


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_side_by_side_free(nb, alpha):
    scene = Scene(split_radius=60, fill_height=45, disorder=alpha)
    modes, fr = run_side_by_side(scene, 500, seed=int(alpha * 10), full_field_every=25)
    assert modes[0] == "full"
    assert modes[1:].count("incremental") >= 0.9 * (len(modes) - 1)
    if alpha == 1.0:   # a deterministic field: redrawing it changes nothing
        assert max(fr[1:]) == 0.0


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.0])
def test_side_by_side_larger(nb, alpha):
    scene = Scene(split_radius=150, fill_height=112, disorder=alpha)
    modes, fr = run_side_by_side(scene, 150, seed=3, full_field_every=50)
    assert set(modes[1:]) == {"incremental"}
    assert np.mean(fr[1:]) < 0.5


@pytest.mark.parametrize("paths", ["free", "directed"])
def test_queue_kept_between_bands(nb, paths):
    """The propagation stops past the band's cost and keeps the rest queued for later bands.

    200 bands with no completion of the field in between: every band equals the
    oracle's, the kept field is exact where the band rule reads it and an upper
    bound elsewhere, and the early stop does happen (nodes are left queued).
    """
    scene = Scene(split_radius=60, fill_height=45, disorder=0.5, paths=paths)
    rng = np.random.default_rng(17)
    graph = RadialCutGraph(scene, strength_field(scene, rng))
    eng, oracle = IncrementalEngine(), ScipyEngine()
    u_max = scene.u_max().ravel()
    queued, above = [], 0
    for i in range(200):
        band = eng.solve(graph)
        check_band(scene, graph.strength, band, reference=oracle.solve(graph))
        queued.append(eng.stats["queued"])
        if i % 20 == 0:
            above += check_partial_field(eng, f"band {i}")
        nodes = nn_nodes(scene, band)
        vals = u_max[nodes] * (0.5 + 0.5 * rng.random(nodes.size))
        eng.notify(graph.update(nodes, vals))
    assert max(queued) > 0 and above > 0
    eng.solve(graph)
    np.testing.assert_allclose(eng.cost_to_go(), eng.reference_cost_to_go(), rtol=1e-12, atol=0)
    assert eng.exact_bound() == np.inf


@pytest.mark.parametrize("paths,rule,stencil", VARIANTS)
def test_side_by_side_variants(nb, paths, rule, stencil):
    scene = Scene(split_radius=30, fill_height=24, disorder=0.43, paths=paths,
                  cost_rule=rule, stencil=stencil)
    run_side_by_side(scene, 60, seed=11, full_field_every=10)


def test_side_by_side_closed_zones(nb):
    # H > R_s: closed bands end on the axis, where the targets' strengths vanish
    scene = Scene(split_radius=20, fill_height=40, disorder=0.0)
    run_side_by_side(scene, 80, seed=5, full_field_every=10)


@settings(max_examples=40, deadline=None)
@given(case=scenes_and_fields(max_radius=7, max_height=6), data=st.data())
def test_updates_hypothesis(case, data):
    """Arbitrary refreshes, with zeros and exact ties: the cost-to-go field stays exact where kept."""
    pytest.importorskip("numba", reason=NO_NUMBA)
    scene, u = case
    graph = RadialCutGraph(scene, u)
    eng = IncrementalEngine()
    for _ in range(4):
        b = eng.solve(graph)
        check_graph_band(graph, b)
        if data.draw(st.booleans()):      # complete the field, or keep the queue for later
            np.testing.assert_allclose(eng.cost_to_go(), eng.reference_cost_to_go(),
                                       rtol=1e-12, atol=0)
        else:
            check_partial_field(eng)
        n = data.draw(st.integers(1, scene.n_sites))
        nodes = np.array(data.draw(st.lists(st.integers(0, scene.n_sites - 1),
                                            min_size=n, max_size=n)))
        scale = data.draw(st.sampled_from([0.0, 1.0, 1e3]))
        vals = np.array(data.draw(st.lists(st.integers(0, 3), min_size=n, max_size=n)),
                        dtype=float) * scale
        # duplicate nodes: the last value wins in the graph, as in numpy assignment
        eng.notify(graph.update(nodes, vals))


# --- state handling ------------------------------------------------------------------
def _setup(seed=0, **kw):
    scene = Scene(split_radius=20, fill_height=15, disorder=0.3, **kw)
    rng = np.random.default_rng(seed)
    return scene, rng, RadialCutGraph(scene, strength_field(scene, rng))


def test_no_notify_is_still_exact(nb):
    scene, rng, g = _setup()
    eng = IncrementalEngine()
    eng.solve(g)
    for _ in range(10):
        nodes = rng.integers(0, scene.n_sites, 30)
        g.update(nodes, scene.u_max().ravel()[nodes] * rng.random(30))  # no notify
        b = eng.solve(g)
        check_graph_band(g, b)
    assert eng.stats["mode"] == "incremental"
    b2 = eng.solve(g)   # nothing changed
    assert eng.stats["mode"] == "unchanged" and b2.cost == b.cost
    g.set_strength(strength_field(scene, rng))   # everything changed: a full solve
    b = eng.solve(g)
    assert eng.stats["mode"] == "full"
    check_graph_band(g, b)


def test_several_notifies_and_graph_swap(nb):
    scene, rng, g = _setup(1)
    eng = IncrementalEngine()
    eng.solve(g)
    for _ in range(3):
        nodes = rng.integers(0, scene.n_sites, 5)
        eng.notify(g.update(nodes, scene.u_max().ravel()[nodes] * rng.random(5)))
    b = eng.solve(g)
    assert eng.stats["mode"] == "incremental"
    check_graph_band(g, b)
    g2 = RadialCutGraph(scene, strength_field(scene, rng))
    eng.notify(np.arange(5))   # stale notification about another graph: ignored
    b = eng.solve(g2)
    assert eng.stats["mode"] == "full"
    check_graph_band(g2, b)
    s3 = Scene(split_radius=9, fill_height=7, paths="directed", cost_rule="arrival")
    g3 = RadialCutGraph(s3, strength_field(s3, rng))
    check_graph_band(g3, eng.solve(g3))


def test_untrusting_mode_catches_unnotified_changes(nb):
    scene, rng, g = _setup(2)
    eng = IncrementalEngine(trust_notify=False)
    eng.solve(g)
    for _ in range(5):
        nodes = rng.integers(0, scene.n_sites, 20)
        pos = g.update(nodes, scene.u_max().ravel()[nodes] * rng.random(20))
        eng.notify(pos[: pos.size // 2])   # half the truth
        check_graph_band(g, eng.solve(g))


def test_bad_notification(nb):
    scene, rng, g = _setup(3)
    eng = IncrementalEngine()
    eng.solve(g)
    eng.notify([g.n_arcs + 5])
    with pytest.raises(ValueError, match="out of range"):
        eng.solve(g)
    b = eng.solve(g)   # recovers with a full solve
    assert eng.stats["mode"] == "full"
    check_graph_band(g, b)


def test_reference_field_does_not_hide_changes(nb):
    scene, rng, g = _setup(5)
    eng = IncrementalEngine()
    eng.solve(g)
    nodes = eng.solve(g).sites
    g.update(nodes, np.zeros(len(nodes)) + 1e9)   # no notify
    eng.reference_cost_to_go()
    b = eng.solve(g)
    assert eng.stats["mode"] == "incremental"
    check_graph_band(g, b)


@pytest.mark.parametrize("paths,rule,stencil", VARIANTS)
def test_implicit_lattice_is_the_csr(nb, paths, rule, stencil):
    """The lattice read from the offsets and strengths gives the CSR's values, bit for bit."""
    scene = Scene(split_radius=25, fill_height=18, disorder=0.3, paths=paths, cost_rule=rule,
                  stencil=stencil)
    rng = np.random.default_rng(8)
    u = strength_field(scene, rng)
    a, b = RadialCutGraph(scene, u), RadialCutGraph(scene, u)
    implicit, csr = IncrementalEngine(), IncrementalEngine()
    u_max = scene.u_max().ravel()
    for i in range(40):
        ba, bb = implicit.solve(a), csr.solve(b)
        if i == 0:
            assert implicit._kfull == len(scene.moves)
            csr._kfull = -1
        assert ba.sites.tolist() == bb.sites.tolist() and ba.cost == bb.cost
        assert np.array_equal(implicit.D, csr.D) and np.array_equal(implicit.succ, csr.succ)
        assert implicit.stats == csr.stats
        nodes = refresh_sites(scene, ba.sites)
        vals = u_max[nodes] * rng.random(nodes.size)
        implicit.notify(a.update(nodes, vals))
        csr.notify(b.update(nodes, vals))
    assert implicit._kfull > 0 and csr._kfull == -1


def test_weights_not_of_the_strengths(nb):
    """Weights written directly (not through the strengths): the engine reads the CSR."""
    scene, rng, g = _setup(6)
    eng = IncrementalEngine()
    band = eng.solve(g)
    assert eng._kfull == 8
    p = g.indptr[g.scene.node(*band.sites[3])]
    g.weight[p] *= 3.0
    eng.notify([p])
    check_graph_band(g, eng.solve(g))
    assert eng._kfull == -1
    for _ in range(5):
        nodes = rng.integers(0, scene.n_sites, 20)
        eng.notify(g.update(nodes, scene.u_max().ravel()[nodes] * rng.random(20)))
        check_graph_band(g, eng.solve(g))
    g.set_strength(strength_field(scene, rng))       # a full solve checks again
    check_graph_band(g, eng.solve(g))
    assert eng._kfull == 8
    nodes = rng.integers(0, scene.n_sites, 20)        # one site's arcs not all notified
    pos = g.update(nodes, scene.u_max().ravel()[nodes] * rng.random(20))
    g.weight[pos[0]] += 1.0
    eng.notify(pos)
    check_graph_band(g, eng.solve(g))
    assert eng._kfull == -1


def test_reversed_csr_keeps_zero_arcs(nb):
    scene, rng, g = _setup(4)
    rev = inc_mod.ReversedGraph(g)
    assert rev.csr.nnz == g.n_arcs
    assert (rev.weight == 0).sum() == (g.weight == 0).sum() > 0
    assert np.shares_memory(rev.csr.data, rev.weight)


def _reverse_rule_by_parts(graph, D, nodes, name):
    """canonical_from_reverse as it was composed: certify, fold, _tied_ends, band_from_nodes."""
    from shearzone_graph.band import band_from_nodes
    from shearzone_graph import band_rule as C

    total = D[graph.source]
    m = nodes.size
    C._kernels()
    if C._certify_py.py_func(nodes, m, D, graph.indptr, graph.head, graph.weight,
                             graph.is_target, C.TIE_RTOL * total) >= 0:
        return None
    d_exit = C._fold_py.py_func(nodes, m - 1, graph.indptr, graph.head, graph.weight)
    c, ends = C._tied_ends(graph, d_exit, int(nodes[-2]), graph.is_target)
    if not ends or not np.isfinite(c):
        return None
    tied = tuple(tuple(int(v) for v in graph.scene.site(t)) for t in ends)
    return band_from_nodes(graph.scene, np.append(nodes[:-1], ends[0]), c, name, tied_ends=tied)


@pytest.mark.parametrize("paths,rule,stencil", VARIANTS)
def test_fused_reverse_rule_equals_its_parts(nb, paths, rule, stencil):
    # the one-pass kernel (compiled and as plain Python) gives the Band the separate
    # steps gave: sites, cost bit for bit, kind, end, tied ends, wall flag; or falls back
    from shearzone_graph import band_rule as C

    rng = np.random.default_rng(13)
    n_tied = n_fallback = 0
    for alpha in (0.0, 0.5, 1.0):
        s = Scene(split_radius=12, fill_height=7, disorder=alpha, paths=paths, cost_rule=rule,
                  stencil=stencil, margin=2 if paths == "free" else None)
        for _ in range(5):
            g = RadialCutGraph(s, strength_field(s, rng))
            eng = IncrementalEngine()
            field = eng.compute(g)
            want = _reverse_rule_by_parts(g, field.D, field.nodes, "incremental")
            got, fell_back = C.canonical_from_reverse(g, field.D, field.nodes, "incremental")
            m = field.nodes.size
            sites = np.empty((m, 2), dtype=np.int64)
            ends = np.empty(16, dtype=np.int64)
            py = C._reverse_py.py_func(field.nodes, m, field.D, g.indptr, g.head, g.weight,
                                       g.is_target, C.TIE_RTOL * field.D[g.source],
                                       s.fill_height + 1, s.r_max, sites, ends)
            assert fell_back == (want is None) == (py[0] <= 0)
            if want is None:
                n_fallback += 1
                continue
            n_tied += len(want.tied_ends) > 1
            assert got.sites.tolist() == want.sites.tolist() == sites.tolist()
            assert got.sites.dtype == want.sites.dtype and not got.sites.flags.writeable
            assert got.cost == want.cost == py[1] and type(got.cost) is float
            assert (got.kind, got.end, got.tied_ends, got.touched_wall, got.engine) == \
                (want.kind, want.end, want.tied_ends, want.touched_wall, want.engine)
            assert got.touched_wall == bool(py[2]) or paths == "directed"
    if rule == "arrival":
        assert n_tied > 0
