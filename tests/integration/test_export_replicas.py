"""``shearzone export --replicas``: a sweep's replicas combined, with the calibrated error bar.

A sweep stores one row per run, each with its own block-jackknife error. The
replica table has one row per scene: the mean over the replicas and their
spread as the error (the estimator docs/accuracy.md calibrates).
"""

import numpy as np
import pandas as pd

from shearzone_graph.analysis import HEADLINE
from shearzone_graph.cli import main
from shearzone_graph.stats import replica_estimate
from shearzone_graph.store import REPLICA_GROUP, ResultStore, combine_rows


def _sweep(tmp_path, replicas):
    g = tmp_path / "g.toml"
    g.write_text(f"[sweep]\nR_s = 10\nH = [4, 12]\nbands = 120\nreplicas = {replicas}\n"
                 "seed = 3\n")
    store = tmp_path / "s.sqlite"
    assert main(["sweep", str(g), "--store", str(store), "--jobs", "1", "-q"]) == 0
    return store


def test_replica_table_is_the_replica_estimate(tmp_path, capsys):
    store = _sweep(tmp_path, 3)
    with ResultStore(store, create=False, readonly=True) as st:
        runs = st.table()
        combined = st.replica_table()
    assert len(runs) == 6 and len(combined) == 2
    assert list(combined["replicas"]) == [3, 3]
    assert list(combined["fill_height"]) == [4, 12]
    for row in combined.itertuples():
        mine = runs[runs["fill_height"] == row.fill_height]
        for k in HEADLINE:
            mean, err, n = replica_estimate(mine[k].to_numpy(float))
            got = (getattr(row, k), getattr(row, f"{k}_err"), getattr(row, f"{k}_n"))
            np.testing.assert_equal(got, (mean, err, n), err_msg=k)
    # the open scene (H/R_s = 0.4) has a surface zone and an error from its three replicas
    open_row = combined[combined["fill_height"] == 4].iloc[0]
    assert np.isfinite(open_row["R_c"]) and open_row["R_c_err"] > 0 and open_row["R_c_n"] == 3
    # the CLI writes the same table
    out = tmp_path / "rep.csv"
    assert main(["export", str(store), "--replicas", "--out", str(out)]) == 0
    assert "wrote 2 scenes (6 runs)" in capsys.readouterr().out
    back = pd.read_csv(out)
    assert list(back.columns) == list(combined.columns)
    np.testing.assert_allclose(back["R_c_err"], combined["R_c_err"], rtol=1e-12)


def test_single_replicas_give_no_error(tmp_path):
    """One run per scene: no spread to measure, so no error (not the jackknife's in disguise)."""
    store = _sweep(tmp_path, 1)
    with ResultStore(store, create=False, readonly=True) as st:
        combined = st.replica_table()
    assert list(combined["replicas"]) == [1, 1]
    for k in HEADLINE:
        assert combined[f"{k}_err"].isna().all(), k


def test_groups_are_scene_length_and_engine():
    t = pd.DataFrame([{**{c: 0 for c in REPLICA_GROUP}, "engine": e, "bands_requested": b,
                       "stationary": True, "surface_status": "ok", "axis_status": "no_zone",
                       "bands": b, "wall_fraction": 0.0, **{k: v for k in HEADLINE}}
                      for e, b, v in [("scipy", 10, 1.0), ("scipy", 10, 3.0), ("scipy", 20, 5.0),
                                      ("incremental", 10, 7.0)]])
    c = combine_rows(t)
    assert list(c["replicas"]) == [2, 1, 1]
    assert list(c[HEADLINE[0]]) == [2.0, 5.0, 7.0]
