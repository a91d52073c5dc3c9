"""A fit's own test: chi^2, dof, p and the error scale, on data whose chi^2 is known exactly."""

import math
import pickle

import numpy as np
import pytest
from scipy.special import erfc

from shearzone_graph.fits import (P_REJECT, FitQuality, ZoneFit, erf_profile, fit_profile_blocks,
                                  fit_quality, profile_quality)


def test_chi2_by_hand():
    # residuals 1, -2, 2 against errors 1, 1, 2: chi2 = 1 + 4 + 1 = 6, one parameter fitted
    q = fit_quality([1.0, -2.0, 2.0], [1.0, 1.0, 2.0], 1)
    assert q.chi2 == 6.0 and q.dof == 2
    # chi^2 with 2 dof has the survival function exp(-x/2)
    assert math.isclose(q.p, math.exp(-3.0), rel_tol=1e-12)
    assert q.rejected and math.isclose(q.scale, math.sqrt(3.0), rel_tol=1e-15)
    # points without a positive error carry no weight and no degree of freedom
    q2 = fit_quality([1.0, -2.0, 2.0, 50.0, 7.0], [1.0, 1.0, 2.0, 0.0, np.nan], 1)
    assert (q2.chi2, q2.dof) == (6.0, 2)


def test_accepted_fit_keeps_its_error_and_rejected_one_is_scaled():
    ok = FitQuality.of(2.0, 2)            # p = exp(-1) = 0.37
    assert not ok.rejected and ok.scale == 1.0
    bad = FitQuality.of(18.0, 3)          # p = 4.4e-4
    assert bad.rejected and math.isclose(bad.scale, math.sqrt(6.0))
    # the boundary: p just above 0.05 is accepted, just below rejected (2 dof: x = -2 ln p)
    assert not FitQuality.of(-2 * math.log(P_REJECT * 1.001), 2).rejected
    assert FitQuality.of(-2 * math.log(P_REJECT * 0.999), 2).rejected
    # a rejected fit whose chi2/dof is below 1 (impossible with dof >= 1 at p < 0.05 but
    # guarded): never narrower
    assert FitQuality.of(0.5, 1).scale == 1.0
    none = FitQuality.of(3.0, 0)
    assert math.isnan(none.p) and not none.rejected and none.scale == 1.0
    assert "not testable" in none.text() and "rejected" in bad.text()


def test_profile_chi2_is_exact_for_known_residuals():
    x = np.arange(20.0)
    f = ZoneFit(9.5, 3.0, 0.1, 0.1, "ok")
    err = np.full(20, 0.02)
    k = np.r_[np.ones(10), -np.ones(10)] * 1.5    # every point 1.5 errors off
    y = 0.5 * erfc((x - 9.5) / 3.0) + k * err
    q = profile_quality(x, y, err, f)
    assert q.dof == 18 and math.isclose(q.chi2, 20 * 1.5 ** 2, rel_tol=1e-12)


def _blocks(truth, n_blocks=40, bands=400, seed=0):
    """Block means of band fractions: binomial draws of ``truth`` per block."""
    rng = np.random.default_rng(seed)
    return rng.binomial(bands, np.clip(truth, 0, 1), size=(n_blocks, truth.size)) / bands


def test_an_erf_profile_passes_and_a_two_step_one_is_rejected():
    x = np.arange(60.0)
    lens = np.full(40, 400.0)
    good = fit_profile_blocks(x, _blocks(erf_profile(x, 30.2, 5.0)), lens)
    assert good.ok and good.dof > 10 and good.p > P_REJECT and not good.quality.rejected
    # two erfs of different widths glued at the centre: no single erf fits it
    two = np.where(x < 30, erf_profile(x, 30.0, 2.0), erf_profile(x, 30.0, 9.0))
    bad = fit_profile_blocks(x, _blocks(two), lens)
    assert bad.status == "ok" and bad.p < 1e-6 and bad.quality.rejected
    assert bad.quality.scale > 2
    # the jackknife errors are reported as they are (docs/accuracy.md): not scaled
    d = bad.to_dict()
    assert {"chi2", "dof", "p"} <= set(d) and d["dof"] == bad.dof


def test_a_fit_record_without_the_test_still_loads():
    f = ZoneFit(1.0, 2.0, 0.1, 0.2, "ok")    # as older code built it
    assert math.isnan(f.chi2) and f.dof == 0 and math.isnan(f.p) and not f.quality.rejected
    old = pickle.loads(pickle.dumps(f))
    old.__dict__.pop("chi2", None)          # a pickle written before the field existed
    assert math.isnan(old.chi2)


@pytest.mark.parametrize("seed", range(3))
def test_the_chi2_follows_its_distribution_for_independent_points(seed):
    """Without correlations between points, a true erf gives chi2/dof near 1."""
    x = np.arange(80.0)
    P = _blocks(erf_profile(x, 40.0, 8.0), n_blocks=60, bands=2000, seed=seed)
    f = fit_profile_blocks(x, P, np.full(60, 2000.0))
    assert 0.5 < f.chi2 / f.dof < 1.6, (f.chi2, f.dof)


def test_the_note_tells_the_fits_status_from_its_chi2_verdict():
    """A rejected fit's note says that the fit converged and, apart from that, what the chi^2
    test says (it read `surface fit [ok]: ... p = 0.00081 (rejected)`, an `ok` beside a
    rejection); a clean fit has no note; a withheld number says why."""
    from shearzone_graph.analysis import fit_note

    x = np.arange(60.0)
    lens = np.full(40, 400.0)
    two = np.where(x < 30, erf_profile(x, 30.0, 2.0), erf_profile(x, 30.0, 9.0))
    bad = fit_profile_blocks(x, _blocks(two), lens)
    note = fit_note("surface", bad)
    assert note.startswith("surface fit converged (status ok); chi2 test: the erf does not "
                           "describe the profile within its errors (chi2/dof = ")
    assert f"p = {bad.p:.2g} < {P_REJECT:g})" in note
    assert "[ok]" not in note and "(rejected)" not in note
    good = fit_profile_blocks(x, _blocks(erf_profile(x, 30.2, 5.0)), lens)
    assert fit_note("surface", good) is None
    withheld = ZoneFit(float("nan"), float("nan"), float("nan"), float("nan"), "at_boundary",
                       reason="fitted h_top = 99 lies outside the lattice")
    assert fit_note("axis", withheld) == "axis fit [at_boundary]: fitted h_top = 99 lies outside the lattice"
