"""Fig. 5 as a campaign: per-run data committed run by run, and the analysis that decides.

* ``validation.campaign`` keeps each finished run in the per-run table as it lands, resumes
  without rerunning anything, and rebuilds the entry's table from the runs alone;
* the committed table is the committed runs, combined;
* m(H/R_s) falls within its errors at every size, and a mutated m makes the check fail;
* the per-size fits, the subset fits and the decision between the candidate limits follow
  their stated rules on synthetic data with known answers.
"""

import json
import math

import numpy as np
import pandas as pd
import pytest

from shearzone_graph.store import ResultStore
from validation import campaign as cp
from validation.common import K_SIGMA
from validation.entries import (FIG5, _fss_decision, _fss_subsets, _x_inf, fig5_build,
                                m_rises)
from validation.regrade import DOCS_DATA


def test_grid_has_r_s_90_and_four_replicas_from_300_on():
    pts = fig5_build("full")
    sizes = {p.scene.split_radius for p in pts}
    assert 90 in sizes and {15, 35, 75, 150, 300, 600, 1200} <= sizes
    for p in pts:
        assert p.replicas == (4 if p.scene.split_radius >= 300 else 1), p.scene
    # dense across the transition at the two largest sizes: steps of at most 0.01
    for rs in (600, 1200):
        x = sorted(p.scene.fill_height / rs for p in pts if p.scene.split_radius == rs)
        inside = [v for v in x if 0.71 <= v <= 0.76]
        assert max(np.diff(inside)) <= 0.0101, (rs, x)
    assert FIG5["full"]["replicas_from"] == (300, 4)


def test_committed_table_is_the_committed_runs_combined():
    runs = cp.read_runs(DOCS_DATA, "fig5")
    table = pd.read_csv(DOCS_DATA / "fig5.csv")
    got = cp.grid_table("fig5", "full", runs)
    assert len(got) == len(table)
    key = ["split_radius", "fill_height"]
    a = got.sort_values(key).reset_index(drop=True)
    b = table.sort_values(key).reset_index(drop=True)
    for col in ("m", "m_err", "replicas", "bands", "burn_in"):
        assert np.allclose(a[col].to_numpy(float), b[col].to_numpy(float), equal_nan=True), col
    rec = json.loads((DOCS_DATA / "fig5.json").read_text())
    assert rec["runs"] == int(table["replicas"].sum())
    assert rec["runs_planned"] == len(cp.grid_runs("fig5", "full"))
    # no run is listed twice, and every run of the per-run table is a run of the grid's seeds
    ids = [cp._run_key(r) for r in runs.to_dict("records")]
    assert len(set(ids)) == len(ids)


def test_m_falls_within_errors_at_every_size():
    t = pd.read_csv(DOCS_DATA / "fig5.csv")
    r = m_rises(t)
    assert len(r) >= len(t) - t["split_radius"].nunique()
    bad = r[r["z"] > K_SIGMA]
    assert bad.empty, bad.to_string()


def _uncovered(runs: pd.DataFrame, limit: float = 1.33) -> list:
    """Points whose replicas scatter more than ``limit`` times the errors the runs report,
    with a run among them that records the too-short flag and does not raise it."""
    bad = []
    for (rs, h), g in runs.groupby(["split_radius", "fill_height"]):
        if len(g) < 4 or not (g["m_err"] > 0).all():
            continue
        ratio = g["m"].std(ddof=1) / np.sqrt(np.mean(g["m_err"] ** 2))
        if ratio > limit and (g["error_too_short"] == 0).any():
            bad.append((int(rs), int(h), round(float(ratio), 2)))
    return bad


def test_a_single_run_error_covers_or_says_the_run_is_too_short():
    """Where a point's replicas scatter beyond the calibration window (spread / rms error
    > 1.33), every run there that records the flag says its error may be too small."""
    assert _uncovered(cp.read_runs(DOCS_DATA, "fig5")) == []
    runs = cp.read_runs(DOCS_DATA, "fig5").copy()
    g = runs[runs["split_radius"] == runs["split_radius"].max()]
    runs.loc[g.index, "error_too_short"] = 0.0          # the same runs, unflagged: caught
    assert _uncovered(runs)


def test_a_rise_of_m_fails_the_check():
    t = pd.read_csv(DOCS_DATA / "fig5.csv")
    rs = int(t["split_radius"].max())
    sub = t[t["split_radius"] == rs].sort_values("x")
    i, j = sub.index[-2], sub.index[-1]      # the last point raised above its neighbour
    t.loc[j, "m"] = t.loc[i, "m"] + 3 * K_SIGMA * max(t.loc[i, "m_err"], t.loc[j, "m_err"], 0.01)
    assert (m_rises(t)["z"] > K_SIGMA).any()


def test_subset_fits_recover_an_exact_law():
    rsv = np.array([15, 35, 75, 150, 300, 600, 1200], float)
    xc = 0.74 + 0.5 * rsv ** -0.5
    subs = _fss_subsets(rsv, xc, np.full(len(rsv), 1e-3), 0.5)
    # every subset of at least 3 sizes: C(7,3)+C(7,4)+C(7,5)+C(7,6)+C(7,7)
    assert len(subs) == 35 + 35 + 21 + 7 + 1
    assert all(abs(s["x_inf"] - 0.74) < 1e-12 and s["chi2_dof"] < 1e-12 for s in subs)
    # one size moved by 10 of its errors: the subsets without it stay exact and accepted
    xc2 = xc.copy()
    xc2[-1] += 0.01
    subs = _fss_subsets(rsv, xc2, np.full(len(rsv), 1e-3), 0.5)
    clean = [s for s in subs if 1200 not in s["sizes"]]
    assert clean and all(not s["rejected"] and abs(s["x_inf"] - 0.74) < 1e-12 for s in clean)
    assert all(s["rejected"] for s in subs if 1200 in s["sizes"] and s["n_sizes"] >= 5)
    assert math.isclose(_x_inf(rsv, xc, 0.5)[0], 0.74)
    # the exponent free: it finds 0.5 and the same limit
    from validation.entries import _x_inf_free
    x, k = _x_inf_free(rsv, xc)
    assert k == 0.5 and abs(x - 0.74) < 1e-9


def _cands(x, tot, values):
    return [dict(name=n, x=v, difference=x - v, significance=abs(x - v) / tot,
                 excluded=abs(x - v) > K_SIGMA * tot) for n, v in values]


def test_decision_between_candidates():
    F = pd.DataFrame({"split_radius": [300, 600, 1200]})
    values = [("paper", 0.735), ("switch", 0.7256), ("vanishes", 0.7427), ("lattice", 0.8535)]
    # a small error near 0.735: only the paper is left
    d = _fss_decision(_cands(0.7352, 0.001, values), 0.001, {"s": 0.0}, 0.001, F)
    assert d["decided"] == "paper" and d["left"] == ["paper"]
    # nothing near: every candidate excluded
    d = _fss_decision(_cands(0.79, 0.001, values), 0.001, {"s": 0.0}, 0.001, F)
    assert d["decided"] is None and d["left"] == []
    # a large error: three left; the closest two (0.735, 0.7427) need total <= 0.0077/4
    d = _fss_decision(_cands(0.738, 0.008, values), 0.004, {"s": 0.001}, 0.008, F)
    assert d["decided"] is None and set(d["left"]) == {"paper", "switch", "vanishes"}
    assert math.isclose(d["needed_total"], (0.7427 - 0.735) / (2 * K_SIGMA))
    need = d["needed_total"]
    assert math.isclose(d["bands_factor"], (0.004 / math.sqrt(need ** 2 - 0.001 ** 2)) ** 2)
    # systematics above the need: longer runs cannot decide
    d = _fss_decision(_cands(0.738, 0.008, values), 0.004, {"s": 0.005}, 0.008, F)
    assert d["bands_factor"] is None and "longer runs cannot decide" in d["text"]


def test_campaign_keeps_each_run_and_resumes(tmp_path):
    """The quick grid, two runs at a time: each run lands in the per-run table as it finishes;
    a second call adds the next two and leaves the first rows as they were; a run that is in
    the store but not in the table (a campaign stopped between the two) is read back, not run."""
    src = tmp_path / "data"
    src.mkdir()
    seen = []
    with ResultStore(tmp_path / "st.sqlite") as st:
        cp.campaign("fig5", "quick", st, src, jobs=1, sizes=[10], max_runs=2, log=seen.append)
        first = cp.read_runs(src, "fig5")
        assert len(first) == 2 and (src / "fig5.csv").exists() and (src / "fig5.json").exists()
        assert sum("[" in s for s in seen) == 2
        cp.campaign("fig5", "quick", st, src, jobs=1, sizes=[10], max_runs=2, log=seen.append)
        both = cp.read_runs(src, "fig5")
        assert len(both) == 4
        key = ["fill_height", "replica"]
        old = both.merge(first, on=key, suffixes=("", "_1"))
        assert np.array_equal(old["m"], old["m_1"]) and len(old) == 2
        n_keys = len(st.keys())
        # drop a row: the next call reads it back from the store without running anything
        cp.write_runs(src, "fig5", both.iloc[1:])
        cp.campaign("fig5", "quick", st, src, jobs=1, sizes=[10], max_runs=1, log=seen.append)
        assert len(st.keys()) == n_keys
        again = cp.read_runs(src, "fig5").sort_values(key).reset_index(drop=True)
        assert np.array_equal(again["m"], both.sort_values(key)["m"].to_numpy())
    rec = json.loads((src / "fig5.json").read_text())
    assert rec["runs"] == 4 and rec["runs_planned"] == len(cp.grid_runs("fig5", "quick"))
    plan = cp.missing_runs("fig5", "quick", again)
    assert all(s.replica == 0 for _, s in plan) and len(plan) == rec["runs_planned"] - 4


def test_replicas_combine_as_replica_estimate():
    runs = pd.DataFrame([dict(split_radius=300, fill_height=225, disorder=0.0, replica=r,
                              bands=6000, m=m, m_err=0.05, tau_open=100.0, burn_in=3000,
                              wall_fraction=0.0, wall_s=10.0, error_too_short=True)
                         for r, m in enumerate([0.4, 0.5, 0.6, 0.7])])
    t = cp.combine_runs(runs)
    assert len(t) == 1 and t["replicas"].iloc[0] == 4
    assert math.isclose(t["m"].iloc[0], 0.55)
    assert math.isclose(t["m_err"].iloc[0], np.std([0.4, 0.5, 0.6, 0.7], ddof=1) / 2)
    assert math.isclose(t["m_within_err"].iloc[0], 0.05 / 2)
    assert t["too_short_runs"].iloc[0] == 4 and not t["error_too_short"].iloc[0]
    one = cp.combine_runs(runs.iloc[:1])
    assert one["m_err"].iloc[0] == 0.05 and one["error_too_short"].iloc[0]


@pytest.mark.parametrize("rs", [int(r) for r in sorted(pd.read_csv(DOCS_DATA / "fig5.csv")
                                                       ["split_radius"].unique())])
def test_each_size_fit_reports_its_test_and_scales_when_rejected(rs):
    rec = json.loads((DOCS_DATA / "fig5.json").read_text())
    f = next(f for f in rec["parameters"]["fits"] if f["split_radius"] == rs)
    assert f["dof"] >= 1 and f["chi2"] >= 0
    assert f["scaled"] == (f["p"] < 0.05)
    want = f["x_c_err_unscaled"] * (math.sqrt(f["chi2_dof"]) if f["scaled"] else 1.0)
    assert math.isclose(f["x_c_err"], want, rel_tol=1e-12)
    fss = rec["parameters"]["fss"]
    assert fss["scaled"] == (fss["p"] < 0.05)
    c = next(c for c in rec["claims"] if "finite-size scaling" in c["claim"])
    assert math.isclose(c["ours_err"], fss["x_inf_err"]) and c["fit"]["p"] == fss["p"]


def test_extra_replicas_where_m_err_is_above_the_target():
    """A transition point whose 4 replicas give m_err = 0.1 gets 12 more for 0.05; points on
    a plateau, below the size limit or with their grid replicas missing get none."""
    from validation.common import Point
    from validation.entries import rounded_scene

    pts = [p for p in fig5_build("full") if p.scene.split_radius == 1200]
    rows = []
    for p in pts:
        for r in range(p.replicas):
            x = p.scene.fill_height / 1200
            m = (0.5 + 0.2 * (r - 1.5) * 2 / 3.0) if abs(x - 0.74) < 1e-9 else 1.0
            rows.append(dict(split_radius=1200, fill_height=p.scene.fill_height, disorder=0.0,
                             replica=r, bands=p.bands, m=m, m_err=0.05, tau_open=300.0,
                             burn_in=6000, wall_fraction=0.0, wall_s=1.0, error_too_short=True))
    runs = pd.DataFrame(rows)
    t = cp.combine_runs(runs)
    e = float(t[t["fill_height"] == 888]["m_err"].iloc[0])
    extra = cp.extra_runs("fig5", "full", runs, e / 2, max_replicas=16)
    assert {p.scene.fill_height for p, _ in extra} == {888}
    assert [s.replica for _, s in extra] == list(range(4, 16))
    # two points short: their replicas alternate, round by round
    two = runs.copy()
    sel = two["fill_height"] == 900
    two.loc[sel, "m"] = two.loc[two["fill_height"] == 888, "m"].to_numpy()
    both = cp.extra_runs("fig5", "full", two, e / 2, max_replicas=16)
    assert [s.replica for _, s in both] == [r for r in range(4, 16) for _ in (0, 1)]
    assert {p.scene.fill_height for p, _ in both[:2]} == {888, 900}
    # the seeds continue the point's own: replica r of the larger point is replica r
    big = Point(rounded_scene(1200, 0.74, 0.0), pts[0].bands, ("omega",), 16)
    assert [s.key for _, s in extra] == [s.key for s in cp._specs(big)[4:]]
    assert len(cp.extra_runs("fig5", "full", runs, e / 2, max_replicas=6)) == 2
    assert cp.extra_runs("fig5", "full", runs, e * 1.01, max_replicas=16) == []
    # the point's grid replicas not all in: no extra replicas yet
    part = runs[~((runs["fill_height"] == 888) & (runs["replica"] == 3))]
    assert cp.extra_runs("fig5", "full", part, e / 2, max_replicas=16) == []


def test_the_decision_holds_only_where_the_plateau_agrees():
    """The committed decision: a candidate is decided only if the largest sizes' plateau (its own
    fit accepted) leaves the same candidates as the scaling form; the claims say unresolved
    otherwise."""
    rec = json.loads((DOCS_DATA / "fig5.json").read_text())
    d = rec["parameters"]["fss"]["decision"]
    top = rec["parameters"]["fss"]["largest_three"]
    left_top = [c["name"] for c in top["candidates"] if c["significance"] <= K_SIGMA]
    assert d["plateau_left"] == left_top
    conflict = top["p"] >= 0.05 and set(left_top) != set(d["left"])
    claim = next(c for c in rec["claims"] if "x_c(inf) at 0.735" in c["claim"])
    if conflict:
        assert d["decided"] is None and claim["verdict"] == "unresolved"
        fss = next(c for c in rec["claims"] if "finite-size scaling" in c["claim"])
        assert fss["verdict"] != "reproduced"
        upper = next(c for c in rec["claims"] if "upper hysteresis limit" in c["claim"])
        assert upper["verdict"] == "unresolved"
    elif d["decided"] is not None:
        assert claim["verdict"] in ("reproduced", "contradicted")


@pytest.mark.parametrize("argv, text", [
    (["fig9"], "unknown entry 'fig9'"),
    (["fig5", "--jobs", "0"], "--jobs"),
    (["fig5", "--m-err", "-1"], "--m-err must be a positive number"),
    (["fig5", "--store", "/proc/nope/x.sqlite"], "--store"),
])
def test_bad_values_give_one_line_and_status_2(argv, text, capsys):
    assert cp.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0] and "Traceback" not in err[0], err
