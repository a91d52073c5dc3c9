"""The compiled helpers of the band step give what their numpy forms give (numba optional)."""

import numpy as np
import pytest

from shearzone_graph import Scene
from shearzone_graph import rules
from shearzone_graph.observables import geometry
from shearzone_graph._numba_args import readonly

pytest.importorskip("numba", reason="numba is not installed (optional extra 'fast')")


@pytest.mark.parametrize("name", ["nn", "path", "nnn"])
def test_refresh_sites_compiled_equal_numpy(name, monkeypatch):
    scene = Scene(split_radius=30, fill_height=20)
    rng = np.random.default_rng(0)
    rule = rules.refresh_rule(name)
    cases = []
    for _ in range(200):
        k = int(rng.integers(0, 40))
        cases.append(np.column_stack([rng.integers(-1, scene.shape[0] + 1, k),
                                      rng.integers(-1, scene.shape[1] + 1, k)]))
    fast = [rule.sites(scene, b) for b in cases]
    monkeypatch.setattr(rules, "_sites_kernel", lambda: None)
    for b, got in zip(cases, fast):
        want = rule.sites(scene, b)
        assert got.dtype == want.dtype and np.array_equal(got, want)


@pytest.mark.parametrize("name", ["nn", "path", "nnn"])
def test_refresh_sites_of_long_walks_compiled_equal_numpy(name, monkeypatch):
    # band-like walks crossing and touching themselves (many repeated neighbours), along
    # the walls and the corners, on a lattice with more rows than columns and the reverse
    rng = np.random.default_rng(5)
    rule = rules.refresh_rule(name)
    cases = []
    for scene in (Scene(split_radius=40, fill_height=10), Scene(split_radius=6, fill_height=30)):
        n_r, n_h = scene.shape
        for _ in range(60):
            steps = rng.integers(-1, 2, size=(int(rng.integers(1, 400)), 2))
            w = np.cumsum(np.vstack([[rng.integers(0, n_r), rng.integers(0, n_h)], steps]), axis=0)
            cases.append((scene, np.column_stack([np.clip(w[:, 0], 0, n_r - 1),
                                                  np.clip(w[:, 1], 0, n_h - 1)])))
    fast = [rule.sites(sc, b) for sc, b in cases]
    monkeypatch.setattr(rules, "_sites_kernel", lambda: None)
    for (sc, b), got in zip(cases, fast):
        want = rule.sites(sc, b)
        assert got.dtype == want.dtype and np.array_equal(got, want)


def test_touches_itself_compiled_equal_numpy(monkeypatch):
    scene = Scene(split_radius=12, fill_height=9)
    geom = geometry.BandGeometry(scene)
    rng = np.random.default_rng(1)
    n_r, n_h = scene.shape
    walls = []
    for _ in range(1500):
        steps = rng.integers(-1, 2, size=(int(rng.integers(1, 30)), 2))
        w = np.cumsum(np.vstack([[rng.integers(0, n_r), rng.integers(0, n_h)], steps]), axis=0)
        walls.append(np.column_stack([np.clip(w[:, 0], 0, n_r - 1),
                                      np.clip(w[:, 1], 0, n_h - 1)]).astype(np.int64))
    fast = [geom.touches_itself(w) for w in walls]
    assert (geom.stamp == -1).all() and 0 < sum(fast) < len(fast)
    monkeypatch.setattr(geometry, "_kernels", lambda: None)
    assert fast == [geom.touches_itself(w) for w in walls]


@pytest.mark.parametrize("stencil", [8, 16])
@pytest.mark.parametrize("paths", ["free", "directed"])
def test_row_crossing_updates_compiled_equal_numpy(stencil, paths):
    """The compiled omega updates sum to the numpy ones (the flood fill checks both)."""
    from shearzone_graph import minimal_band, strength_field

    rng = np.random.default_rng(7)
    for _ in range(40):
        s = Scene(split_radius=int(rng.integers(2, 30)), fill_height=int(rng.integers(1, 30)),
                  disorder=float(rng.choice([0.0, 0.5, 1.0])), stencil=stencil, paths=paths)
        sites = minimal_band(s, strength_field(s, rng), "scipy").sites.astype(np.int64)
        kb, _ = geometry.knight_blockers(sites)
        n_r, n_h = s.shape
        got = geometry._omega2_kernel()(readonly(sites),   # as the package calls it
                                           readonly(np.ascontiguousarray(kb, dtype=np.int64)),
                                           n_r, n_h)
        want = geometry._omega2_updates_numpy(sites, kb, n_r, n_h)
        np.testing.assert_array_equal(geometry.dense_from_updates(s, *got),
                                      geometry.dense_from_updates(s, *want))


def test_conformance_over_many_fields_of_one_scene_builds_the_topology_once(monkeypatch):
    from shearzone_graph import graph, strength_field
    from shearzone_graph.testing import conformance

    built = []
    real = graph.Topology.__init__

    def counting(self, *a, **k):
        built.append(1)
        real(self, *a, **k)

    monkeypatch.setattr(graph.Topology, "__init__", counting)
    graph._topology.cache_clear()
    scene = Scene(split_radius=40, fill_height=30, paths="directed")
    cases = [(scene, strength_field(scene, i)) for i in range(25)]
    rep = conformance("dag-numba", cases)
    assert rep.n_cases == 25 and not rep.failures
    assert len(built) == 1


def test_knight_step_test_compiled_equals_numpy_and_keeps_omega(monkeypatch):
    # the compiled "any knight step" test (which lets stencil-8 bands skip the blocker
    # construction) agrees with Stencil.is_knight, and omega's updates are unchanged
    from shearzone_graph.rules import Stencil

    rng = np.random.default_rng(3)
    has = geometry._knight_kernel()
    moves = np.array([(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (-1, -1), (1, -1), (-1, 1),
                      (1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1)])
    scene = Scene(split_radius=30, fill_height=20, stencil=16)
    geom = geometry.BandGeometry(scene)
    paths, n_knight = [], 0
    for _ in range(400):
        k = int(rng.integers(1, 40))
        pick = rng.integers(0, 8 if rng.random() < 0.5 else 16, size=k - 1)
        w = np.cumsum(np.vstack([[15, 0], moves[pick]]), axis=0).astype(np.int64)
        want = bool(Stencil.is_knight(np.diff(w, axis=0)).any()) if k > 1 else False
        assert has(readonly(w)) == want
        n_knight += want
        paths.append(w[(w[:, 0] >= 0) & (w[:, 0] < scene.shape[0]) & (w[:, 1] >= 0)
                       & (w[:, 1] < scene.shape[1])])
    assert 0 < n_knight < 400
    fast = [geom.omega2_updates(p) for p in paths if len(p) >= 2]
    monkeypatch.setattr(geometry, "_knight_kernel", lambda: None)
    for p, got in zip([p for p in paths if len(p) >= 2], fast):
        want = geom.omega2_updates(p)
        assert (got is None) == (want is None)
        if got is not None:
            assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
