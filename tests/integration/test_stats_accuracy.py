"""docs/accuracy.md's reference and recommendation tables are the committed accuracy.json."""

import json
from pathlib import Path

import pandas as pd
import pytest

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "figures" / "accuracy"


def test_reference_and_recommendation_rows_are_the_committed_numbers():
    page = (ROOT / "docs" / "accuracy.md").read_text()
    rec = json.loads((DATA / "accuracy.json").read_text())
    for r in rec["reference"]:
        row = (f"| {r['stencil']} | {r['Rc']:.4f} ± {r['Rc_err']:.4f} | {r['W']:.3f} ± "
               f"{r['W_err']:.3f} | {r['seconds']:.1f} |")
        assert row in page, row
    for r in rec["recommendation"]:
        pct = f"{r['target'] * 100:g}%"
        ach = f"{r['achieved'] * 100:.2g}%"
        secs = f"{r['seconds']:.2g}"
        row = (f"| {pct} | {r['split_radius']} | {r['bands']} | {r['stencil']} | {r['engine']} | "
               f"{secs} | {ach} |")
        assert row in page, row


def test_engines_agree_in_every_row():
    """With the band rule the engine changes only the time (the page says so): the committed
    table's rows agree engine for engine, and its smallest row, run again now on both
    engines, gives one result, the committed one."""
    from benchmarks.accuracy import run

    d = pd.read_csv(DATA / "accuracy.csv")
    trials = d[d["role"] == "trial"]
    t = trials.pivot_table(index=["split_radius", "bands", "stencil"], columns="engine",
                           values="Rc")
    assert len(t) > 1 and (t["scipy"] == t["incremental"]).all()
    small = trials.sort_values(["split_radius", "bands", "stencil"]).iloc[0]
    rs, bands, stencil = int(small["split_radius"]), int(small["bands"]), int(small["stencil"])
    now = {e: run(rs, bands, stencil, e, 2) for e in ("scipy", "incremental")}
    assert {k: v for k, v in now["scipy"].items() if k not in ("engine", "seconds")} == \
        {k: v for k, v in now["incremental"].items() if k not in ("engine", "seconds")}
    committed = trials[(trials["split_radius"] == rs) & (trials["bands"] == bands)
                       & (trials["stencil"] == stencil) & (trials["engine"] == "scipy")].iloc[0]
    assert now["scipy"]["burn_in"] == committed["burn_in"]
    assert now["scipy"]["status"] == committed["status"]
    # the bands are the same; the fit's last digits (its errors' a little more) may move
    # with the fitting code
    for q, rel in (("Rc", 1e-6), ("W", 1e-6), ("Rc_err", 1e-4), ("W_err", 1e-4)):
        assert now["scipy"][q] == pytest.approx(committed[q], rel=rel), q


@pytest.mark.slow
def test_single_run_errors_cover_or_say_they_are_too_short(full, tmp_path):
    """Single runs: the ratio of the runs that bound their own error is ~1; short runs say so.

    The bounded form (two tiny scenes, 12-16 runs each; ~15 s) in the default suite, the
    table of docs/accuracy.md with ``--full``. Tolerance: 3 standard errors of the ratio.
    """
    import math

    from shearzone_graph import Scene, simulate
    from shearzone_graph.stats import MIN_BLOCKS
    from validation import calibration

    form = "full" if full else "bounded"
    runs, tab = calibration.study(form, None, estimators=("single",), log=lambda s: None)
    ok = tab[(tab["estimator"] == "single_ok") & (tab["runs"] >= calibration.MIN_GRADED)]
    assert len(ok) >= 1
    for r in ok.itertuples():
        tol = 3 / math.sqrt(2 * (r.runs - 1))
        assert abs(r.ratio - 1) <= tol, (r.split_radius, r.fill_height, r.observable, r.ratio, tol)
    # a run far too short for its own error is flagged, and its note says how long would do
    res = simulate(Scene(split_radius=12, fill_height=6), bands=96, rng=3, progress=False)
    assert res.error_too_short and res.bands_needed > res.bands
    assert res.n_blocks >= min(MIN_BLOCKS, 2) and res.summary()["error_too_short"]
    assert any(n.startswith("error_too_short:") and f"{res.bands_needed} bands" in n
               for n in res.notes)
