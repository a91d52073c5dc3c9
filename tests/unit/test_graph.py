import numpy as np
import pytest
from scipy.sparse import csgraph

from shearzone_graph import RadialCutGraph, Scene, strength_field, validate_strength


def expected_arcs(scene):
    """Count arcs by brute force: every live site times its in-lattice moves, plus one sink arc per target."""
    n_r, n_h = scene.shape
    t = scene.target_mask()
    n = 0
    for r in range(n_r):
        for h in range(n_h):
            if t[r, h]:
                n += 1
                continue
            for dr, dh in scene.moves:
                n += 0 <= r + dr < n_r and 0 <= h + dh < n_h
    return n


@pytest.mark.parametrize("paths", ["free", "directed"])
@pytest.mark.parametrize("stencil", [8, 16])
def test_arc_count_and_explicit_zeros_survive(paths, stencil):
    s = Scene(split_radius=6, fill_height=4, paths=paths, stencil=stencil, cost_rule="arrival")
    u = np.zeros(s.shape)  # every weight is an explicit zero
    g = RadialCutGraph(s, u)
    assert g.n_arcs == expected_arcs(s) == g.csr.nnz
    d = csgraph.dijkstra(g.csr, indices=g.source)
    assert d[g.sink] == 0.0  # with zero edges dropped this would be inf


def test_targets_are_absorbing():
    s = Scene(split_radius=4, fill_height=3)
    g = RadialCutGraph(s, strength_field(s, rng=0))
    targets = np.flatnonzero(s.target_mask().ravel())
    for t in targets:
        assert list(g.head[g.indptr[t]:g.indptr[t + 1]]) == [g.sink]


def test_weight_array_is_matrix_data():
    s = Scene(split_radius=4, fill_height=3)
    g = RadialCutGraph(s, strength_field(s, rng=0))
    assert np.shares_memory(g.csr.data, g.weight)


@pytest.mark.parametrize("rule", ["midpoint", "arrival"])
@pytest.mark.parametrize("paths", ["free", "directed"])
def test_in_place_update_equals_rebuild(rule, paths, rng):
    s = Scene(split_radius=9, fill_height=6, cost_rule=rule, paths=paths, stencil=16)
    g = RadialCutGraph(s, strength_field(s, rng))
    G = g.to_networkx()
    for _ in range(5):
        nodes = rng.choice(s.n_sites, size=7, replace=False)
        vals = rng.random(7) * 50
        g.update(nodes, vals)
    fresh = RadialCutGraph(s, g.strength)
    np.testing.assert_array_equal(g.csr.data, fresh.csr.data)
    np.testing.assert_array_equal(g.csr.indices, fresh.csr.indices)
    for t, h, w in zip(g.tail, g.head, g.weight):
        assert G.edges[g._label(t), g._label(h)]["weight"] == w


def test_update_touches_only_incident_arcs(rng):
    s = Scene(split_radius=9, fill_height=6)
    g = RadialCutGraph(s, strength_field(s, rng))
    before = g.weight.copy()
    node = int(s.node(5, 3))
    pos = g.update([node], [123.0])
    changed = np.flatnonzero(before != g.weight)
    assert set(changed) <= set(pos)
    assert set(np.unique(pos)) == set(np.flatnonzero((g.tail == node) | (g.head == node)))


def test_update_refuses_bad_values():
    s = Scene(split_radius=4, fill_height=3)
    g = RadialCutGraph(s, strength_field(s, rng=0))
    with pytest.raises(ValueError, match="finite"):
        g.update([5], [np.nan])
    with pytest.raises(ValueError, match="finite"):
        g.update([5], [-1.0])


@pytest.mark.parametrize("bad,match", [
    (lambda s: np.zeros((2, 2)), "shape"),
    (lambda s: np.full(s.shape, np.nan), "finite"),
    (lambda s: np.full(s.shape, np.inf), "finite"),
    (lambda s: -np.ones(s.shape), ">= 0"),
    (lambda s: np.full(s.shape, "a"), "numeric"),
    (lambda s: np.ones(s.shape, dtype=complex), "real"),
])
def test_strength_validation(bad, match):
    s = Scene(split_radius=4, fill_height=3)
    with pytest.raises(ValueError, match=match):
        validate_strength(s, bad(s))


# --- topology built once, in CSR order; compiled and numpy weights agree to the bit ----------
def _lexsorted_arcs(scene):
    """The arcs by brute force, sorted by (tail, head): the order the CSR must have."""
    n_r, n_h = scene.shape
    t = scene.target_mask()
    arcs = []
    for r in range(n_r):
        for h in range(n_h):
            v = r * n_h + h
            if t[r, h]:
                arcs.append((v, n_r * n_h, 0.0))
                continue
            for dr, dh in scene.moves:
                if 0 <= r + dr < n_r and 0 <= h + dh < n_h:
                    arcs.append((v, (r + dr) * n_h + h + dh, float(np.hypot(dr, dh))))
    arcs.sort()
    return np.array(arcs).T


@pytest.mark.parametrize("paths", ["free", "directed"])
@pytest.mark.parametrize("stencil", [8, 16])
@pytest.mark.parametrize("height", [1, 2, 3, 5])
def test_arcs_are_generated_in_csr_order(paths, stencil, height):
    s = Scene(split_radius=5, fill_height=height, paths=paths, stencil=stencil)
    g = RadialCutGraph(s, strength_field(s, rng=0))
    tail, head, length = _lexsorted_arcs(s)
    np.testing.assert_array_equal(g.tail, tail)
    np.testing.assert_array_equal(g.head, head)
    np.testing.assert_array_equal(g.length, length)
    np.testing.assert_array_equal(np.diff(g.indptr), np.bincount(g.tail, minlength=g.n_nodes))


def test_topology_is_cached_shared_and_read_only():
    from shearzone_graph.graph import topology

    s = Scene(split_radius=7, fill_height=5)
    a = RadialCutGraph(s, strength_field(s, rng=0))
    b = RadialCutGraph(s.replace(disorder=0.9, cost_rule="arrival"), strength_field(s, rng=1))
    assert a.topology is b.topology is topology(s)
    assert a.head is b.head and np.shares_memory(a.csr.indices, b.csr.indices)
    with pytest.raises(ValueError, match="read-only"):
        a.head[0] = 1
    assert topology(s.replace(stencil=16)) is not topology(s)


@pytest.mark.parametrize("rule", ["midpoint", "arrival"])
@pytest.mark.parametrize("paths", ["free", "directed"])
def test_compiled_and_numpy_weights_are_identical(rule, paths, rng):
    pytest.importorskip("numba", reason="numba is not installed (optional extra 'fast'); "
                        "only the numpy weights exist then")
    s = Scene(split_radius=12, fill_height=9, cost_rule=rule, paths=paths, stencil=16)
    u = strength_field(s, rng) * rng.choice([1e-300, 1.0, 1e300])
    fast, slow = RadialCutGraph(s, u, compiled=True), RadialCutGraph(s, u, compiled=False)
    np.testing.assert_array_equal(fast.weight, slow.weight)
    for _ in range(4):
        nodes = np.unique(rng.choice(s.n_sites, size=20, replace=False))
        vals = rng.random(nodes.size) * rng.choice([1e-5, 1.0, 1e200])
        np.testing.assert_array_equal(fast.update(nodes, vals), slow.update(nodes, vals))
        np.testing.assert_array_equal(fast.weight, slow.weight)
    np.testing.assert_array_equal(fast.weight, RadialCutGraph(s, fast.strength).weight)


def test_update_refuses_sites_off_the_lattice():
    s = Scene(split_radius=4, fill_height=3)
    g = RadialCutGraph(s, strength_field(s, rng=0))
    with pytest.raises(ValueError, match="site numbers must be in"):
        g.update([s.n_sites], [1.0])
