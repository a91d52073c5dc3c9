"""One band's omega field: the directed row rule against the flood fill, and the fits."""

import numpy as np
import pytest
from hypothesis import given, strategies as st

from shearzone_graph import (Scene, band_omega2_directed, band_omega2_flood, erf_profile,
                             fit_profile, fit_profile_blocks, minimal_band, strength_field)
from shearzone_graph.testing import scenes_and_fields


@given(scenes_and_fields(paths="directed", max_radius=12, max_height=10))
def test_directed_rule_equals_flood_fill(case):
    scene, u = case
    b = minimal_band(scene, u, "dag")
    np.testing.assert_array_equal(band_omega2_directed(scene, b.sites),
                                  band_omega2_flood(scene, b.sites))


@pytest.mark.parametrize("stencil", [8, 16])
def test_directed_rule_equals_flood_fill_many_bands(stencil):
    rng = np.random.default_rng(5)
    for _ in range(150):
        s = Scene(split_radius=int(rng.integers(2, 40)), fill_height=int(rng.integers(1, 40)),
                  disorder=float(rng.choice([0.0, 0.5, 1.0])), paths="directed", stencil=stencil)
        b = minimal_band(s, strength_field(s, rng), "dag")
        np.testing.assert_array_equal(band_omega2_directed(s, b.sites), band_omega2_flood(s, b.sites))


def test_flood_fill_by_hand():
    # R_s = 3, H = 2, margin 1; band (3,0) -> (2,1) -> (2,2): inner = left of it.
    #   h=2   .  .  B  .  .        2*omega:  2 2 1 0 0
    #   h=1   .  .  B  .  .                  2 2 1 0 0
    #   h=0   .  .  .  B  .                  2 2 2 1 0
    s = Scene(split_radius=3, fill_height=2, margin=1)
    sites = np.array([[3, 0], [2, 1], [2, 2]])
    got = band_omega2_flood(s, sites)
    want = np.array([[2, 2, 2], [2, 2, 2], [2, 1, 1], [1, 0, 0], [0, 0, 0]])
    np.testing.assert_array_equal(got, want)


def test_knight_gap_does_not_leak():
    # Knight (-1, +2) from (3,0) to (2,2): it passes between (2,1) (inner) and (3,1) (outer).
    s = Scene(split_radius=3, fill_height=2, margin=1, stencil=16)
    sites = np.array([[3, 0], [2, 2]])
    got = band_omega2_flood(s, sites)
    assert got[2, 1] == 2 and got[3, 1] == 0 and got[4, 0] == 0 and got[0, 2] == 2
    # closed band along the bottom to the axis: nothing is inner
    cl = np.array([[3, 0], [2, 0], [1, 0], [0, 0]])
    assert band_omega2_flood(s, cl).max() == 1


@given(st.floats(1.0, 25.0), st.floats(1.2, 6.0), st.integers(0, 2**31))
def test_fit_recovers_synthetic_erf(offset, width, seed):
    """Blocks of step profiles whose steps are N(center, width/sqrt2): the mean is the erf.

    The jackknife error must cover the truth: |fit - truth| < 5 err (+ a
    small model allowance for the lattice sampling of the step).
    """
    center = 3 * width + offset          # clear of the axis: a zone at x = 0 is "at_boundary"
    rng = np.random.default_rng(seed)
    x = np.arange(0, 60.0)
    ends = rng.normal(center, width / np.sqrt(2), (16, 400))
    blocks = (x[None, None, :] < ends[:, :, None]).mean(axis=1)
    f = fit_profile_blocks(x, blocks)
    assert f.status == "ok", f
    assert abs(f.position - center) < 5 * f.position_err + 0.02
    assert abs(f.width - width) < 5 * f.width_err + 0.02


def test_fit_statuses():
    x = np.arange(30.0)
    assert fit_profile(x, (x < 12.0).astype(float)).status == "narrower_than_lattice"
    assert fit_profile(x, (x < 12.0).astype(float)).position == pytest.approx(11.5)
    assert fit_profile(x, np.zeros(30)).status == "no_open_bands"
    assert fit_profile(x, np.ones(30), kind="axis").status == "no_closed_bands"
    wall = erf_profile(x, 27.0, 4.0)           # still ~0.3 at the wall
    assert fit_profile(x, wall).status == "at_boundary"
    f = fit_profile(x, np.zeros(30))
    assert np.isnan(f.position) and np.isnan(f.width)
