"""Validation: quick forms that test physics, grading rules that can fail, docs bound to data.

* every entry's quick form runs (one test each, well under 20 s), writes its PNG,
  CSV and JSON, shows the physics it is about (e.g. the quick Fig. 5 transition
  lies between H/R_s = 0.70 and 0.85), and regrades to the same claims from its CSV;
* the grading rule: a 5-sigma deviation is contradicted, a 1-sigma one reproduced, an
  unresolved effect says what would resolve it;
* the committed claims (docs/figures/validation/*.json) are what the committed CSVs
  give, and docs/validation.md's table is what those claims print;
* grids never list a scene twice, and grids grouped by H/R_s have exact H/R_s;
* the error bars of independent replicas cover (validation/calibration.py; the
  full table with ``--full``), and docs/accuracy.md's table is the committed one.
"""

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from shearzone_graph.store import ResultStore
from validation import calibration
from validation.__main__ import main
from validation.common import (GRADES, K_SIGMA, REGISTRY, grade, grade_apart, grade_exceeds,
                               run_entry)
from validation.regrade import DOCS_DATA, regrade
from validation.report import claim_rows

ROOT = Path(__file__).resolve().parents[2]


def _physics_fig1(out):
    t = pd.read_csv(out / "fig1.csv").sort_values("fill_height")
    assert t["m"].iloc[0] > 0.9 and t["m"].iloc[-1] < 0.1, t[["fill_height", "m"]]


def _physics_fig2(out):
    t = pd.read_csv(out / "fig2.csv")
    for (a, rs), sub in t.groupby(["disorder", "split_radius"]):
        rc = sub.sort_values("x")["Rc_over_Rs"].to_numpy()
        assert np.all(np.diff(rc) < 0), f"R_c/R_s does not fall with H at alpha={a}, R_s={rs}: {rc}"


def _physics_fig3(out):
    t = pd.read_csv(out / "fig3.csv")
    for (a, rs), sub in t.groupby(["disorder", "split_radius"]):
        w = sub.sort_values("x")["W"].to_numpy()
        assert np.all(np.diff(w) > 0), f"W does not grow with H at alpha={a}, R_s={rs}: {w}"


def _physics_fig4(out):
    t = pd.read_csv(out / "fig4.csv")
    assert (t["h_top"] > 0).all() and (t["h_top"] < t["fill_height"]).all(), t[["fill_height", "h_top"]]


def _physics_fig5(out):
    rec = json.loads((out / "fig5.json").read_text())
    xc = [f["x_c"] for f in rec["parameters"]["fits"]]
    assert xc and all(0.70 <= x <= 0.85 for x in xc), xc


def _physics_path(out):
    rec = json.loads((out / "claim_path_refresh.json").read_text())
    nn, path = (c for c in rec["claims"])
    # refresh 'path': the mean strength creeps up, resolved (the quick run's fixed seeds)
    assert path["ours"] > 0 and path["significance"] > K_SIGMA, (nn, path)


def _physics_variants(out):
    t = pd.read_csv(out / "variants.csv")
    assert t["Rc_over_Rs"].between(0.5, 1.0).all(), t[["variant", "Rc_over_Rs"]]


PHYSICS = {"fig1": _physics_fig1, "fig2": _physics_fig2, "fig3": _physics_fig3,
           "fig4": _physics_fig4, "fig5": _physics_fig5, "claim_path_refresh": _physics_path,
           "variants": _physics_variants}


def test_every_entry_has_a_physics_check():
    assert set(PHYSICS) == set(REGISTRY)


def _same_claims(a, b):
    assert [c["claim"] for c in a] == [c["claim"] for c in b]
    for x, y in zip(a, b):
        assert x["verdict"] == y["verdict"], x["claim"]
        for k in ("ours", "ours_err", "total_err", "significance"):
            u, v = x.get(k), y.get(k)
            if u is None or v is None:
                assert u is None and v is None, (x["claim"], k, u, v)
            else:
                assert math.isclose(u, v, rel_tol=1e-9, abs_tol=1e-12), (x["claim"], k, u, v)


@pytest.mark.slow
@pytest.mark.parametrize("name", list(REGISTRY))
def test_quick_form(name, tmp_path):
    store = ResultStore(tmp_path / "v.sqlite")
    out = tmp_path / "quick"
    rec = run_entry(REGISTRY[name], "quick", out, jobs=1, store=store, log=lambda s: None)
    for ext in ("png", "csv", "json"):
        assert (out / f"{name}.{ext}").stat().st_size > (1000 if ext == "png" else 0)
    assert rec["version"] and rec["root_seed"] and rec["claims"]
    assert all(c["verdict"] in GRADES for c in rec["claims"])
    PHYSICS[name](out)
    # the CSV alone regrades every claim to the same numbers
    _same_claims(regrade(name, "quick", src=out)["claims"], rec["claims"])


def test_rerun_computes_nothing(tmp_path):
    """A second run of an entry finds every point in the store."""
    from validation import entries

    store = ResultStore(tmp_path / "v.sqlite")
    old = entries.FIG1["quick"]
    entries.FIG1["quick"] = dict(old, rs=10, H=(5, 7, 10), bands=60)
    try:
        log = []
        run_entry(REGISTRY["fig1"], "quick", tmp_path, 1, store, log=log.append)
        assert any("ran 3 of 3" in s for s in log)
        log.clear()
        run_entry(REGISTRY["fig1"], "quick", tmp_path, 1, store, log=log.append)
        assert not log
    finally:
        entries.FIG1["quick"] = old


def test_extend_runs_only_the_new_points(tmp_path):
    """validation.extend appends the grid's new points to the committed table; the result
    regrades from its CSV alone, and its run record counts the old and the new runs."""
    from validation import entries
    from validation.extend import extend

    store = ResultStore(tmp_path / "v.sqlite")
    old = entries.FIG1["quick"]
    try:
        entries.FIG1["quick"] = dict(old, rs=10, H=(5, 10), bands=60)
        first = run_entry(REGISTRY["fig1"], "quick", tmp_path, 1, store, log=lambda s: None)
        entries.FIG1["quick"] = dict(old, rs=10, H=(5, 7, 10), bands=60)
        log = []
        rec = extend("fig1", "quick", ResultStore(tmp_path / "new.sqlite"), src=tmp_path,
                     log=log.append)
        assert any("ran 1 of 1" in s for s in log)
        assert sorted(pd.read_csv(tmp_path / "fig1.csv")["fill_height"]) == [5, 7, 10]
        assert rec["points"] == 3 and rec["bands_total"] == first["bands_total"] + 60
        assert [p["fill_height"] for p in rec["extended_with"]] == [7]
        _same_claims(regrade("fig1", "quick", src=tmp_path)["claims"], rec["claims"])
    finally:
        entries.FIG1["quick"] = old


def test_unknown_entry_is_an_error(tmp_path, capsys):
    assert main(["run", "nope", "--out", str(tmp_path)]) == 2
    assert "unknown entry" in capsys.readouterr().err


# --- the grading rule ---------------------------------------------------------------------
def test_grade_rule_can_fail():
    c = grade("x", 1.0 + 5e-3, 1e-3, 1.0)
    assert c.verdict == "contradicted" and "contradicted: ours lies 5.0 total errors" in c.detail
    c = grade("x", 1.0 + 1e-3, 1e-3, 1.0)
    assert c.verdict == "reproduced" and math.isclose(c.significance, 1.0)
    # a measured systematic widens the total error in quadrature
    c = grade("x", 1.0 + 5e-3, 1e-3, 1.0, {"finite size": 3e-3})
    assert math.isclose(c.total_err, math.sqrt(1e-6 + 9e-6)) and c.verdict == "reproduced"
    assert grade("x", float("nan"), 1e-3, 1.0).verdict == "not tested"
    # one-sided: an unresolved effect is not reproduced (and says what would resolve it); one
    # resolved on the other side is contradicted
    assert grade_exceeds("x", 3.0, 1.0, 0.0).verdict == "reproduced"
    c = grade_exceeds("x", 1.5, 1.0, 0.0)
    assert c.verdict == "unresolved" and "needs a total error below 0.75 (now 1" in c.detail
    assert grade_exceeds("x", 3.0, 1.0, 5.0, below=True).verdict == "unresolved"
    c = grade_exceeds("x", 8.0, 1.0, 5.0, below=True)
    assert c.verdict == "contradicted" and "other side of 5" in c.detail
    assert grade_exceeds("x", 1.0, 1.0, 5.0, below=True).verdict == "reproduced"
    assert K_SIGMA == 2.0   # stated once, in docs/validation.md as well
    assert "within 2 total errors" in (ROOT / "docs" / "validation.md").read_text()


def test_a_window_that_holds_the_alternative_is_unresolved():
    # beta = 0.66 +- 0.1 against 2/3: within the window, but so is 1/2 (2/3 - 0.2 < 1/2)
    c = grade("x", 0.66, 0.1, 2 / 3, alternatives={"beta": 0.5})
    assert c.verdict == "unresolved" and "beta = 0.5" in c.detail and "window" in c.detail
    assert "telling them apart needs a total error below 0.042" in c.detail
    # the same number with a window that excludes 1/2 is reproduced
    assert grade("x", 0.66, 0.05, 2 / 3, alternatives={"beta": 0.5}).verdict == "reproduced"
    # a difference from the window stays one
    assert grade("x", 0.9, 0.05, 2 / 3, alternatives={"beta": 0.5}).verdict == "contradicted"
    # "breaks": |k - 2/3| > K_SIGMA total errors, not > 0
    c = grade_apart("x", 0.735, 0.04, 2 / 3, "k = 2/3 (no break)")
    assert c.verdict == "unresolved" and "k = 2/3 (no break)" in c.detail
    assert "needs a total error below" in c.detail
    assert math.isclose(c.difference, 0.735 - 2 / 3) and c.significance < K_SIGMA
    assert grade_apart("x", 0.9, 0.04, 2 / 3).verdict == "reproduced"
    assert grade_apart("x", 0.6, 0.01, 2 / 3).verdict == "reproduced"
    assert grade_apart("x", float("nan"), 0.01, 2 / 3).verdict == "not tested"


def test_an_unknown_systematic_is_never_dropped():
    # on the statistical error alone this is reproduced (0.5 errors); the systematic is unknown
    for c in (grade("x", 1.0 + 5e-4, 1e-3, 1.0, {"size range": float("nan")}),
              grade_exceeds("x", 10.0, 1.0, 0.0, {"size range": float("nan")}),
              grade_apart("x", 10.0, 1.0, 0.0, systematics={"size range": float("nan")})):
        assert c.verdict == "unresolved" and "systematic unknown (size range" in c.detail
        assert "decided by measuring size range" in c.detail
    c = grade("x", 1.0, 1e-3, 1.0, undecided="two sizes: no degree of freedom")
    assert c.verdict == "unresolved" and "two sizes" in c.detail
    assert GRADES == ("reproduced", "contradicted", "unresolved", "not tested")


def test_committed_claims_cannot_pass_with_the_alternative_in_their_window():
    """No committed claim is reproduced with the obvious alternative inside its window, or with
    an unknown systematic."""
    fig3 = json.loads((DOCS_DATA / "fig3.json").read_text())
    fig4 = json.loads((DOCS_DATA / "fig4.json").read_text())
    betas = [c for c in fig3["claims"] if "beta close to 2/3" in c["claim"]]
    assert betas
    for c in betas:
        inside = abs(0.5 - 2 / 3) <= K_SIGMA * c["total_err"]
        assert c["verdict"] in (("unresolved", "contradicted") if inside else
                                ("reproduced", "contradicted")), c["claim"]
    assert any(c["verdict"] == "unresolved" for c in betas)
    for c in fig3["claims"] + fig4["claims"]:
        if "breaks near" in c["claim"] or "W_c deviates" in c["claim"]:
            reproduced = abs(c["ours"] - 2 / 3) > K_SIGMA * c["total_err"]
            assert c["verdict"] == ("reproduced" if reproduced else "unresolved"), c["claim"]
        if any(v is None for v in c["systematics"].values()):
            assert c["verdict"] == "unresolved", c["claim"]
    two = next(c for c in fig4["claims"] if "W_c ~ R_s^(2/3) at H/R_s=2 " in c["claim"])
    assert two["verdict"] == "unresolved" and "two sizes" in two["detail"]
    near = next(c for c in fig4["claims"] if "near the transition h_top" in c["claim"])
    assert "status ok" in near["detail"] or (near["verdict"] == "unresolved"
                                             and "ends at the boundary" in near["detail"])


def test_a_rejected_fit_scales_its_error_and_cannot_give_a_reproduced():
    from shearzone_graph.fits import FitQuality

    accepted, rejected = FitQuality.of(2.0, 2), FitQuality.of(18.0, 3)   # p 0.37 and 4.4e-4
    s = math.sqrt(6.0)
    # an accepted fit: the error as it is, the verdict as without a fit
    c = grade("x", 1.0 + 5e-3, 1e-3, 1.0, fit=accepted)
    assert c.verdict == "contradicted" and c.ours_err == 1e-3 and c.fit["p"] == accepted.p
    # a rejected fit: the error scaled by sqrt(chi2/dof), the table says so
    c = grade("x", 1.0 + 1e-3, 1e-3, 1.0, fit=rejected)
    assert c.verdict == "reproduced" and math.isclose(c.ours_err, 1e-3 * s)
    assert math.isclose(c.significance, 1.0 / s) and "scaled" in c.detail
    assert "(scaled ×2.45)" in claim_rows({"entry": "e", "form": "full",
                                           "claims": [c.to_dict()]})[0]
    # 4 unscaled errors off: the scaling alone would make it agree, which it may not
    c = grade("x", 1.0 + 4e-3, 1e-3, 1.0, fit=rejected)
    assert math.isclose(c.significance, 4.0 / s) and c.significance < K_SIGMA
    assert c.verdict == "unresolved" and "a rejected fit cannot make a claim reproduced" in c.detail
    assert grade("x", 1.0 + 4e-3, 1e-3, 1.0, fit=accepted).verdict == "contradicted"
    # one-sided: 3 errors above is reproduced on an accepted fit, not on a rejected one
    assert grade_exceeds("x", 3.0, 1.0, 0.0, fit=accepted).verdict == "reproduced"
    c = grade_exceeds("x", 3.0, 1.0, 0.0, fit=rejected)
    assert c.verdict == "unresolved" and math.isclose(c.significance, 3.0 / s)


def test_the_exponent_fits_have_their_exact_chi2():
    from validation.entries import _m_quality, _mstep, weighted_line

    # residuals +1, -1, -1, +1 errors are orthogonal to the line: it is fitted exactly
    lx = np.array([0.0, 1.0, 2.0, 3.0])
    e = np.full(4, 0.1)
    slope, err, q = weighted_line(lx, 0.5 + 2.0 * lx + np.array([1, -1, -1, 1]) * e, e)
    assert math.isclose(slope, 2.0, rel_tol=1e-12)
    assert math.isclose(q.chi2, 4.0, rel_tol=1e-12) and q.dof == 2 and not q.rejected
    assert math.isclose(q.p, math.exp(-2.0), rel_tol=1e-12)
    # Fig. 5's per-size fit: its weights floor the errors at 0.01, as the fit does
    x = np.linspace(0.6, 0.9, 5)
    m = _mstep(x, 0.75, 0.05) + np.array([0.02, 0.0, -0.01, 0.0, 0.0])
    q = _m_quality(x, m, np.array([0.01, 0.005, 0.01, 0.0, 0.02]), (0.75, 0.05))
    assert math.isclose(q.chi2, 4.0 + 1.0, rel_tol=1e-9) and q.dof == 3


@pytest.mark.parametrize("form", ["quick", "full"])
def test_grids_list_each_scene_once(form):
    for name, e in REGISTRY.items():
        scenes = [p.scene for p in e.build(form)]
        assert len(set(scenes)) == len(scenes), name


def test_inexact_height_ratio_is_refused():
    from validation.entries import scene

    with pytest.raises(ValueError, match="not a positive integer"):
        scene(90, 1.25, 0.43)
    assert scene(90, 1.2, 0.43).fill_height == 108


# --- the committed docs are the committed data --------------------------------------------
COMMITTED = [n for n in REGISTRY if (DOCS_DATA / f"{n}.json").exists()]   # the page's order


def test_every_entry_has_committed_claims():
    assert set(COMMITTED) == set(REGISTRY)
    for name in REGISTRY:
        assert (DOCS_DATA / f"{name}.csv").exists() and (DOCS_DATA / f"{name}.png").exists()


@pytest.mark.parametrize("name", COMMITTED)
def test_committed_claims_are_what_the_committed_data_give(name, tmp_path):
    rec = json.loads((DOCS_DATA / f"{name}.json").read_text())
    got = regrade(name, rec["form"], src=DOCS_DATA, out=None)
    _same_claims(got["claims"], rec["claims"])
    # and docs/validation.md prints exactly these rows
    page = (ROOT / "docs" / "validation.md").read_text()
    for row in claim_rows(dict(rec, claims=got["claims"])):   # the committed run's provenance
        assert row in page, f"docs/validation.md lacks or changed the row:\n{row}"


def test_the_transition_fit_is_the_least_squares_fit():
    """Fig. 5's fit of m(H/R_s) (all bootstrap replicates at once) reaches the weighted
    least-squares minimum that scipy's curve_fit finds, on the committed data of every size and
    on bootstrap redraws of them: chi2 no higher (in flat valleys, where curve_fit stops at its
    tolerance, the parameters may differ by 1e-3 at equal chi2); and
    a data set it cannot fit is reported as failed, not returned as a number."""
    from scipy.optimize import curve_fit

    from validation.entries import _M_BOUNDS, _fit_m_many, _mstep

    t = pd.read_csv(DOCS_DATA / "fig5.csv")
    t["x"] = t["fill_height"] / t["split_radius"]
    rng = np.random.default_rng(3)
    for rs, sub in t.groupby("split_radius"):
        sub = sub.sort_values("x")
        x, m, e = sub["x"].to_numpy(), sub["m"].to_numpy(), sub["m_err"].fillna(0).to_numpy()
        sig = np.maximum(e, 0.01)
        data = [m] + [np.clip(m + rng.normal(0, sig), 0, 1) for _ in range(5)]
        P, ok = _fit_m_many(x, data, e, (0.75, 0.1))
        assert ok.all(), rs
        for p, d in zip(P, data):
            q = curve_fit(_mstep, x, d, p0=(0.75, 0.1), sigma=sig, bounds=_M_BOUNDS)[0]
            chi2 = [float((((d - _mstep(x, *v)) / sig) ** 2).sum()) for v in (p, q)]
            assert chi2[0] <= chi2[1] * (1 + 1e-12) + 1e-14, (rs, chi2)
            assert np.allclose(p, q, rtol=1e-2), (rs, p, q)   # the same minimum, not another
    x = np.linspace(0.5, 1.0, 6)
    _, ok = _fit_m_many(x, [np.full(6, np.nan), np.r_[1, 1, 1, 0, 0, 0.0]], np.zeros(6), (0.75, 0.1))
    assert list(ok) == [False, True]


def test_docs_table_has_no_stale_rows():
    page = (ROOT / "docs" / "validation.md").read_text()
    lines = page.splitlines()
    start = lines.index("| claim | paper | ours (± stat) | total error | verdict | reproduce with |")
    end = lines.index("", start)
    table = lines[start + 2:end]   # the claims table, header and rule left out
    want = [r for n in COMMITTED for r in claim_rows(json.loads((DOCS_DATA / f"{n}.json").read_text()))]
    assert table == want


# --- calibration -----------------------------------------------------------------------------
@pytest.mark.slow
def test_replica_error_bars_cover(full, tmp_path):
    """Scatter of independent replica means against their reported errors: ratio ~ 1.

    The tolerance is 3 standard errors of the ratio, 3 / sqrt(2 (K - 1)) (a 0.3% false
    alarm per observable at these fixed seeds).
    """
    form = "full" if full else "quick"
    runs, tab = calibration.study(form, tmp_path, estimators=("replicas",), log=lambda s: None)
    rep = tab[tab["estimator"] == "replicas"]
    assert len(rep) == sum(len(cs.observables) for cs in calibration.SCENES[form])
    for r in rep.itertuples():
        tol = 3 / math.sqrt(2 * (r.runs - 1))
        assert abs(r.ratio - 1) <= tol, (r.split_radius, r.fill_height, r.observable, r.ratio, tol)


def test_accuracy_page_shows_the_committed_calibration():
    d = ROOT / "docs" / "figures" / "accuracy"
    tab = pd.read_csv(d / "calibration.csv")
    runs = pd.read_csv(d / "calibration_runs.csv")
    scenes = calibration.SCENES[json.loads((d / "calibration.json").read_text())["form"]]
    again = calibration.table(runs, scenes)
    assert np.allclose(again["ratio"], tab["ratio"], rtol=1e-9, equal_nan=True)
    page = (ROOT / "docs" / "accuracy.md").read_text()
    assert calibration.markdown(tab) in page
    # the numbers the page states about the table are the table's (a changed ratio moves them)
    assert calibration.summary(tab) in page
    moved = tab.copy()
    moved.loc[moved["estimator"] == "replicas", "ratio"] *= 1.01
    assert calibration.summary(moved) not in page
    # every single-run row of runs not flagged (enough of them to grade) lies in the band
    ok = tab[(tab["estimator"] == "single_ok") & (tab["runs"] >= calibration.MIN_GRADED)]
    assert ok["within"].all(), ok[~ok["within"]]


def test_committed_continuum_table_is_the_continuum():
    """validation/unger_curves.csv holds what the continuum solver gives (two rows re-solved)."""
    from shearzone_graph.continuum import unger_curves
    from validation import continuum_table

    t = continuum_table.curves()
    again = unger_curves([0.3, 1.0])
    for col in ("Rc_over_Rs", "htop_over_Rs"):
        for x, v in zip(again["H_over_Rs"], again[col]):
            if np.isfinite(v):
                assert math.isclose(continuum_table.at(x, col), v, rel_tol=1e-6), (x, col)
    assert len(t) == len(continuum_table.grid())
    tr = continuum_table.transition()
    assert tr.closed_appears < tr.switch < tr.open_vanishes


def test_accuracy_page_shows_the_committed_stationarity_study():
    from validation import stationarity

    d = ROOT / "docs" / "figures" / "accuracy"
    runs = pd.read_csv(d / "stationarity_runs.csv")
    tab = pd.read_csv(d / "stationarity.csv")
    again = stationarity.table(runs)
    assert np.allclose(again["shift"], tab["shift"], rtol=1e-9)
    assert stationarity.markdown(tab) in (ROOT / "docs" / "accuracy.md").read_text()


def test_stationarity_study_runs(tmp_path):
    """The quick study: every discard analysed, shifts finite, the MSER burn-in the smallest."""
    from validation import stationarity

    runs, tab = stationarity.study("quick", tmp_path)
    assert len(tab) == 2 * len(stationarity.OBS) and np.isfinite(tab["shift"]).all()
    assert (tab["burn_in"] >= tab["burn_in_mser"]).all()


def test_lattice_limit_table_is_what_the_lattice_gives():
    """validation/lattice_limit.csv: the alpha = 1 bands re-solved at R_s = 90 and 150."""
    from validation import lattice_limit

    t = lattice_limit.read()
    pts = [(90, 90), (90, 72), (150, 180)]
    got = pd.DataFrame(lattice_limit.rows(pts, log=lambda s: None))
    for r in got.itertuples():
        row = t[(t["stencil"] == r.stencil) & (t["split_radius"] == r.split_radius)
                & (t["fill_height"] == r.fill_height)].iloc[0]
        assert row["kind"] == r.kind and row["end_h"] == r.end_h and row["end_r"] == r.end_r
    # the grid's closed range is all there, both stencils
    assert len(t) == 2 * len(lattice_limit.grid_points())
    # stencil 8 at alpha = 1 runs along the bottom (h_top = 0) wherever it is closed
    assert (t[(t["stencil"] == 8) & (t["kind"] == "closed")]["end_h"] == 0).all()
