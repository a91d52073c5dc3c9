"""validation/profile_fit.py: the erf and half-Gaussian deviations, and the claims on them."""

import numpy as np
import pandas as pd
import pytest

from shearzone_graph.fits import erf_profile
from validation import profile_fit
from validation.entries import _erf_claims, _half_gaussian_claims


def test_an_exact_profile_has_no_deviation():
    h = np.arange(60, dtype=float)
    w, dev = profile_fit.half_gaussian(h, np.exp(-(h / 12.5) ** 2))
    assert w == pytest.approx(12.5, rel=1e-4) and dev < 1e-5
    f, dev = profile_fit.deviation(h, erf_profile(h, 30.0, 6.0), "axis")
    assert f.position == pytest.approx(30.0) and dev < 1e-6


def test_the_deviation_is_the_largest_miss():
    r = np.arange(100, dtype=float)
    y = erf_profile(r, 70.0, 5.0)
    y[20] += 0.03                      # one point off by 3% of Omega, far from the zone
    _, dev = profile_fit.deviation(r, y, "surface")
    assert dev == pytest.approx(0.03, abs=2e-3)


def test_a_row_pools_replicas_and_their_jackknife():
    r = np.arange(100, dtype=float)
    rng = np.random.default_rng(3)
    ys = [np.clip(erf_profile(r, 70.0, 5.0) + rng.normal(0, 0.004, r.size), 0, 1) for _ in range(4)]
    row = profile_fit.row("surface", 90, 36, r, ys, [5000] * 4)
    assert row["replicas"] == 4 and row["bands"] == 20000
    assert row["position"] == pytest.approx(70.0, abs=0.5)
    assert 0 < row["max_dev"] < 0.02 and row["max_dev_err"] > 0
    assert row["from_start"] == pytest.approx(14.0, rel=0.05)


def test_the_committed_table_holds_every_scene():
    t = profile_fit.read()
    want = ({("surface", profile_fit.SURFACE[0], h) for h in profile_fit.SURFACE[1]}
            | {("axis", profile_fit.AXIS[0], h) for h in profile_fit.AXIS[1]}
            | {("axis", rs, h) for rs, h in profile_fit.HALF})
    assert set(zip(t["profile"], t["split_radius"], t["fill_height"])) == want
    assert t["max_dev"].notna().all() and (t["max_dev_err"] > 0).all()


def test_the_claims_follow_the_table(monkeypatch):
    """A worse erf fit (or a better half-Gaussian) in the table flips the verdicts."""
    t = profile_fit.read()
    assert _erf_claims("surface")[0].verdict == "reproduced"
    worse = t.copy()
    worse.loc[worse["profile"] == "surface", "max_dev"] = 0.05
    monkeypatch.setattr(profile_fit, "read", lambda: worse)
    assert _erf_claims("surface")[0].verdict == "contradicted"
    good = t.copy()
    good["half_gauss_dev"] = 0.002
    good["half_gauss_dev_err"] = 0.001
    monkeypatch.setattr(profile_fit, "read", lambda: good)
    fails, works = _half_gaussian_claims()
    assert fails.verdict == "contradicted" and works.verdict == "reproduced"


def test_a_short_study_runs(tmp_path, monkeypatch):
    """The command end to end on two small scenes (a bounded form of the full study)."""
    monkeypatch.setattr(profile_fit, "SURFACE", (20, (8,)))
    monkeypatch.setattr(profile_fit, "AXIS", (20, (30,)))
    monkeypatch.setattr(profile_fit, "HALF", ())
    out = tmp_path / "p.csv"
    assert profile_fit.main(["--replicas", "2", "--bands", "300", "--out", str(out)]) == 0
    t = pd.read_csv(out)
    assert list(t["profile"]) == ["surface", "axis"]
    assert t["half_gauss_dev"].notna().iloc[1]


def test_a_committed_row_is_what_its_runs_give():
    """One scene of validation/profile_fit.csv rerun from its seeds (Fig. 3's R_s = 90,
    H = 18: 4 replicas of 6000 bands) gives the committed row (the dynamics and the fits are
    the same on every CPU and engine; docs/reproducibility.md)."""
    t = profile_fit.read()
    want = t[(t["profile"] == "surface") & (t["fill_height"] == 18)].iloc[0]
    x, ys, used = profile_fit._profiles("surface", 90, 18, int(want["replicas"]),
                                        int(want["bands_per_replica"]), profile_fit.SEED)
    got = profile_fit.row("surface", 90, 18, x, ys, used)
    assert got["bands"] == want["bands"]
    for k in ("position", "width", "max_dev", "max_dev_err", "chi2"):
        assert got[k] == pytest.approx(want[k], rel=1e-9), k


@pytest.mark.parametrize("argv, text", [
    (["--replicas", "1"], "--replicas: must be >= 2"),
    (["--bands", "x"], "--bands: expected an integer"),
    (["--out", "/nonexistent-folder/p.csv"], "no such folder"),
])
def test_bad_values_give_one_line_and_status_2(argv, text, capsys):
    assert profile_fit.main(argv) == 2
    err = capsys.readouterr().err
    assert text in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
