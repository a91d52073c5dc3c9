"""Sweep grids, seeds that do not depend on scheduling, and the process-pool and Dask executors."""

import json
import sqlite3

import numpy as np
import pytest

from shearzone_graph.config import ConfigError, sweep_grid
from shearzone_graph.store import SCALAR_COLUMNS, TIMING_COLUMNS, ResultStore
from shearzone_graph.sweep import (DaskExecutor, ExecutorError, LocalExecutor, RunSpec, plan_sweep, run_sweep,
                                   scene_word)

SMALL = {"sweep": {"R_s": [10, 14], "height_ratio": [0.5], "alpha": 0.5, "bands": 120,
                   "replicas": 2, "seed": 5}}


def test_grid_axes_ranges_and_aliases():
    g = sweep_grid({"sweep": {"split_radius": {"start": 20, "stop": 40, "step": 10},
                              "height_ratio": {"start": 0.1, "stop": 0.3, "step": 0.1},
                              "disorder": {"start": 0.0, "stop": 1.0, "num": 3},
                              "paths": ["free", "directed"], "bands": [50, 100]}})
    assert g.axes["split_radius"] == [20, 30, 40]
    assert g.axes["height_ratio"] == [0.1, 0.2, 0.3]  # stop included, no 0.30000000000000004
    assert g.axes["disorder"] == [0.0, 0.5, 1.0]
    pts = g.points()
    assert len(pts) == 3 * 3 * 3 * 2 * 2
    first = pts[0]
    assert (first.scene.split_radius, first.scene.fill_height, first.scene.disorder,
            first.scene.paths, first.bands) == (20, 2, 0.0, "free", 50)
    # canonical order: the last axis (bands) varies fastest
    assert [p.bands for p in pts[:2]] == [50, 100]
    assert sweep_grid({"sweep": {"R_s": 10, "H": [3, 4]}}).axes["fill_height"] == [3, 4]


def test_duplicate_points_are_kept_once():
    # at R_s = 10, ratios 0.31 and 0.29 both round to H = 3
    g = sweep_grid({"sweep": {"R_s": 10, "height_ratio": [0.31, 0.29], "replicas": 2}})
    assert len(g.points()) == 2


@pytest.mark.parametrize("table, field", [
    ({"R_s": 10, "H": 5, "colour": "red"}, "colour"),
    ({"R_s": 10, "H": 5, "height_ratio": 0.5}, "height_ratio"),
    ({"R_s": 10}, "fill_height"),
    ({"R_s": 10, "H": 5, "alpha": [0.5, 1.5]}, "disorder"),
    ({"R_s": [-3], "H": 5}, "split_radius"),
    ({"R_s": 10, "H": 0}, "fill_height"),
    ({"R_s": 10, "H": 5, "paths": "bent"}, "paths"),
    ({"R_s": 10, "H": 5, "engine": "warp"}, "engine"),
    ({"R_s": 10, "H": 5, "engine": "dag"}, "dag"),  # free paths: the DAG engine refuses
    ({"R_s": 10, "H": 5, "replicas": 0}, "replicas"),
    ({"R_s": 10, "H": 5, "bands": 0}, "bands"),
    ({"R_s": {"start": 10, "stop": 5, "step": 1}, "H": 5}, "split_radius"),
    ({"R_s": {"start": 10, "stop": 20}, "H": 5}, "split_radius"),
    ({"R_s": 10, "height_ratio": -0.5}, "height_ratio"),
])
def test_bad_grids_name_the_field(table, field):
    with pytest.raises(ConfigError, match=field):
        sweep_grid({"sweep": table})


def test_seeds_follow_the_scene_not_the_grid():
    a = plan_sweep(sweep_grid({"sweep": {"R_s": 10, "H": 5, "alpha": [0.4, 0.5], "seed": 1}}))
    b = plan_sweep(sweep_grid({"sweep": {"R_s": 10, "H": 5, "alpha": [0.6, 0.5, 0.4],
                                         "seed": 1}}))
    ka = {s.scene.disorder: s.key for s in a}
    kb = {s.scene.disorder: s.key for s in b}
    assert ka[0.4] == kb[0.4] and ka[0.5] == kb[0.5]
    assert len({*ka.values(), kb[0.6]}) == 3
    s = a[0]
    assert s.spawn_key == (scene_word(s.scene), 0)
    assert RunSpec.from_dict(json.loads(json.dumps(s.to_dict()))) == s
    other_root = plan_sweep(sweep_grid({"sweep": {"R_s": 10, "H": 5, "alpha": 0.4, "seed": 2}}))
    assert other_root[0].key != ka[0.4]


def _contents(path):
    """Everything a run stored except what measures the machine (timings, dates)."""
    keep = [c for c in SCALAR_COLUMNS if c not in TIMING_COLUMNS]
    con = sqlite3.connect(path)
    try:
        rows = {r[0]: r[1:] for r in con.execute(
            f"SELECT key, {', '.join(keep)}, scene_json, config_json FROM runs")}
        arrays = {(k, n): bytes(b) for k, n, b in con.execute("SELECT key, name, npy FROM arrays")}
    finally:
        con.close()
    return rows, arrays


def _sweep(path, executor, grid=SMALL):
    with ResultStore(path) as st:
        rep = run_sweep(sweep_grid(grid), st, executor, progress=False)
        assert st.integrity_check() == "ok"
    return rep


def test_pool_size_and_order_do_not_change_results(tmp_path):
    rep1 = _sweep(tmp_path / "serial.sqlite", LocalExecutor(1))
    rep2 = _sweep(tmp_path / "pool.sqlite", LocalExecutor(2))
    assert rep1.done == rep2.done == 4 and rep1.ok and rep2.ok
    assert _contents(tmp_path / "serial.sqlite") == _contents(tmp_path / "pool.sqlite")
    # a rerun skips everything; the results of a run agree with the store
    again = _sweep(tmp_path / "pool.sqlite", LocalExecutor(2))
    assert (again.done, again.skipped) == (0, 4)
    specs = plan_sweep(sweep_grid(SMALL))
    from shearzone_graph import simulate

    s = specs[3]
    res = simulate(s.scene, bands=s.bands, engine=s.engine, rng=s.seed_sequence(),
                   progress=False)
    with ResultStore(tmp_path / "pool.sqlite") as st:
        got = st.get(s.key)
    np.testing.assert_array_equal(got["arrays"]["omega"], res.omega)
    assert got["replica"] == 1 and got["R_c"] == res.surface.position


def test_failed_runs_are_reported_not_stored(tmp_path, monkeypatch):
    import shearzone_graph.sweep as sw

    real = sw.execute_run

    def flaky(spec):
        if spec["replica"] == 1:
            raise RuntimeError("worker lost")
        return real(spec)

    monkeypatch.setattr(sw, "execute_run", flaky)
    rep = _sweep(tmp_path / "s.sqlite", LocalExecutor(1))
    assert rep.done == 2 and len(rep.failed) == 2
    monkeypatch.setattr(sw, "execute_run", real)
    rep = _sweep(tmp_path / "s.sqlite", LocalExecutor(1))
    assert (rep.done, rep.skipped) == (2, 2)


def test_dask_cluster_gives_the_same_store_as_the_pool(tmp_path):
    distributed = pytest.importorskip(
        "distributed", reason="the dask extra is not installed (pip install 'dask[distributed]')")
    _sweep(tmp_path / "pool.sqlite", LocalExecutor(1))   # = the pool: test_pool_size_and_order_...
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        with DaskExecutor(cluster.scheduler_address) as ex:
            rep = _sweep(tmp_path / "dask.sqlite", ex)
            assert rep.done == 4 and rep.ok
            # a real two-worker cluster, not a local fallback
            assert len(ex.client.scheduler_info()["workers"]) == 2
    pool, dask = _contents(tmp_path / "pool.sqlite"), _contents(tmp_path / "dask.sqlite")
    assert pool[0].keys() == dask[0].keys() and len(pool[0]) == 4
    assert pool == dask


def test_unreachable_scheduler_is_a_clear_error():
    pytest.importorskip(
        "distributed", reason="the dask extra is not installed (pip install 'dask[distributed]')")
    with pytest.raises(ExecutorError, match="cannot connect to 'tcp://127.0.0.1:9'"):
        DaskExecutor("tcp://127.0.0.1:9", timeout="1s")


@pytest.mark.parametrize("module", ["config", "store", "sweep"])
def test_docstring_examples(module):
    import doctest
    import importlib

    mod = importlib.import_module(f"shearzone_graph.{module}")
    res = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert res.failed == 0 and res.attempted > 0
