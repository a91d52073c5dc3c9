"""The alpha = 1 continuum limit (Unger model) and how the lattice approaches it."""

import math

import numpy as np
import pytest

from shearzone_graph.continuum import (UngerTransition, band_curve, bottom_radius,
                                       discretised_band, discretised_transition,
                                       small_height_gap, unger_band, unger_curves,
                                       unger_transition)
from shearzone_graph.engines import minimal_band
from shearzone_graph.scene import Scene
from shearzone_graph.strength import strength_field

BANDS = [(0.25, "open"), (0.5, "open"), (0.72, "open"), (0.72, "closed"), (1.0, "closed"),
         (2.0, "closed"), (3.0, "closed")]


# --- the curve ------------------------------------------------------------

@pytest.mark.parametrize("H,kind", BANDS)
def test_cost_integrated_along_curve_equals_reported_cost(H, kind):
    b = unger_band(H, kind, n_points=4001)
    r, h = b.r, b.h
    ds = np.hypot(np.diff(r), np.diff(h))
    rm, hm = (r[1:] + r[:-1]) / 2, (h[1:] + h[:-1]) / 2
    S = np.sum(rm ** 2 * (H - hm) * ds)          # re-integrated, midpoint rule
    assert S == pytest.approx(b.cost, rel=1e-6)
    # and arc length: the points are where the ODE put them
    assert np.sum(ds) == pytest.approx(b.s[-1], rel=1e-6)


@pytest.mark.parametrize("H,kind", BANDS)
def test_curve_starts_at_split_and_ends_on_target(H, kind):
    c = band_curve(H, kind)
    assert c[0] == pytest.approx([1.0, 0.0], abs=1e-9)
    if kind == "open":
        assert c[-1, 1] == H and 0 < c[-1, 0] < 1
        assert np.all(c[:, 1] <= H) and np.all(c[:, 0] > 0)
    else:
        assert c[-1, 0] == 0 and 0 < c[-1, 1] < H
        assert np.all(c[:, 1] < H) and np.all(c[:, 0] >= 0)
    assert np.all(c[:, 1] >= -1e-12)


@pytest.mark.parametrize("H", [0.25, 0.5, 0.72])
def test_open_band_meets_surface_vertically(H):
    b = unger_band(H, "open", n_points=4001)
    z = H - b.h[:-1]
    slope = np.gradient(b.r[:-1], b.h[:-1])       # dr/dh along the curve
    near = (z < 0.02 * H) & (z > 1e-4 * H)
    assert near.sum() > 5
    # local solution r = R_c + z^2 / (2 R_c): dr/dh = -z / R_c -> 0 at the surface
    assert np.allclose(slope[near], -z[near] / b.end, rtol=0.05, atol=1e-6)
    assert abs(slope[near][-1]) < 1e-3


@pytest.mark.parametrize("H", [0.72, 1.0, 2.0])
def test_closed_band_meets_axis_horizontally(H):
    b = unger_band(H, "closed", n_points=4001)
    r = b.r[:-1]
    slope = np.gradient(b.h[:-1], r)              # dh/dr along the curve
    near = (r < 0.02) & (r > 1e-4)
    assert near.sum() > 5
    # local solution h = h_top - r^2 / (6 (H - h_top)): dh/dr = -r / (3 (H - h_top))
    assert np.allclose(slope[near], -r[near] / (3 * (H - b.end)), rtol=0.05, atol=1e-6)
    assert abs(slope[near][-1]) < 1e-3


def test_extremal_shot_back_hits_the_split_point():
    for H, kind in BANDS:
        b = unger_band(H, kind)
        G, S = bottom_radius(kind, b.end, H)
        assert G == pytest.approx(1.0, abs=1e-10)
        assert S == pytest.approx(b.cost, rel=1e-12)


# --- asymptote ------------------------------------------------------------

def test_small_height_asymptote_holds_to_its_order():
    H = np.array([0.02, 0.05, 0.1, 0.2])
    gap = 1 - unger_curves(H).Rc_over_Rs.to_numpy()
    # leading order: (gap - H^2/2) / H^4 -> 1/4
    c4 = (gap - H ** 2 / 2) / H ** 4
    assert c4[0] == pytest.approx(0.25, abs=2e-3)
    assert np.all(np.diff(np.abs(c4 - 0.25)) > 0)         # approaches 1/4 as H -> 0
    # with the H^4 term the remainder is O(H^6): bounded coefficient
    c6 = (gap - small_height_gap(H)) / H ** 6
    assert np.all(np.abs(c6) < 0.3)
    assert np.all(np.abs(gap - small_height_gap(H, order=2)) < 0.3 * H ** 4)


# --- the two methods ------------------------------------------------------

@pytest.mark.parametrize("H,kind", [(0.25, "open"), (0.5, "open"), (0.72, "open"),
                                    (0.72, "closed"), (1.0, "closed"), (2.0, "closed")])
def test_shooting_and_discretised_path_agree(H, kind):
    b = unger_band(H, kind)
    end, S = discretised_band(H, kind)
    assert end == pytest.approx(b.end, rel=1e-4)       # >= 3 significant digits (measured ~1e-6)
    assert S == pytest.approx(b.cost, rel=1e-6)


def test_switch_agrees_between_methods():
    assert discretised_transition() == pytest.approx(unger_transition().switch, rel=1e-6)


# --- transition and table -------------------------------------------------

def test_transition_hysteresis():
    t = unger_transition()
    assert isinstance(t, UngerTransition)
    assert 0.6 < t.closed_appears < t.switch < t.open_vanishes < 0.8
    d = 1e-3
    df = unger_curves([t.closed_appears - d, t.closed_appears + d,
                       t.open_vanishes - d, t.open_vanishes + d])
    assert np.isnan(df.S_closed[0]) and np.isfinite(df.S_closed[1])
    assert np.isfinite(df.S_open[2]) and np.isnan(df.S_open[3])
    df = unger_curves([t.switch - d, t.switch + d])
    assert list(df.global_branch) == ["open", "closed"]
    assert unger_transition() is t                      # cached


def test_unger_curves_table():
    df = unger_curves([0.02, 0.5, 0.72, 1.0, 3.0])
    assert list(df.columns) == ["H_over_Rs", "S_open", "Rc_over_Rs", "S_closed",
                                "htop_over_Rs", "global_branch"]
    assert list(df.global_branch) == ["open", "open", "open", "closed", "closed"]
    assert df.S_closed.isna().tolist() == [True, True, False, False, False]
    assert df.S_open.isna().tolist() == [False, False, False, True, True]
    assert df.Rc_over_Rs[0] == pytest.approx(1 - small_height_gap(0.02), abs=1e-9)


def test_bad_input():
    with pytest.raises(ValueError):
        unger_curves([-0.5])
    with pytest.raises(ValueError):
        unger_band(0.5, "sideways")
    assert unger_band(0.3, "closed") is None
    with pytest.raises(ValueError):
        band_curve(1.5, "open")


# --- the lattice at alpha = 1 ---------------------------------------------
# Tolerances measured by validation/lattice_bias.py (docs/continuum.md): at
# R_s = 300, stencil 16, lattice - continuum = -0.0041 (R_c at 0.5), -0.028
# (R_c at 0.7), +0.031 (h_top at 1.0), and the switch H = 217.5 vs 217.7.
# The bias is the stencil's angular (Finsler) bias; it does not shrink with R_s.

R_S = 300


def _lattice(H):
    s = Scene(split_radius=R_S, fill_height=H, disorder=1.0, stencil=16, paths="free")
    return minimal_band(s, strength_field(s, rng=0))


@pytest.mark.parametrize("ratio,kind,tol", [(0.5, "open", 0.008), (0.7, "open", 0.04),
                                             (1.0, "closed", 0.045)])
def test_lattice_band_ends_near_continuum(ratio, kind, tol):
    H = round(ratio * R_S)
    band = _lattice(H)
    assert band.kind == kind and not band.touched_wall
    c = unger_curves([H / R_S]).iloc[0]
    if kind == "open":
        assert abs(band.end[0] / R_S - c.Rc_over_Rs) < tol
    else:
        assert abs(band.end[1] / R_S - c.htop_over_Rs) < tol
    # the lattice cost is the continuum cost times the stencil's length excess (< 3 %)
    S = c.S_open if kind == "open" else c.S_closed
    assert 1.0 < band.cost / (R_S ** 4 * S) < 1.03


def test_lattice_switch_near_continuum_switch():
    sw = unger_transition().switch * R_S                # 217.7
    assert _lattice(math.floor(sw - 3)).kind == "open"
    assert _lattice(math.ceil(sw + 3)).kind == "closed"


def test_fast_shots_are_the_dense_shots():
    """bottom_radius's shots (the Fortran DOP853, crossing found by Newton) reach the line
    that solve_ivp's terminal events find, at the same point: G and S to 1e-9, over both
    families, ends near and far from the corner, thin and deep layers."""
    from shearzone_graph.continuum.rays import _shoot

    rng = np.random.default_rng(11)
    cases = [("open", rng.uniform(0.02, 2.0), rng.uniform(0.05, 1.3)) for _ in range(25)]
    cases += [("closed", f * H, H) for f, H in zip(rng.uniform(0.001, 0.999, 25),
                                                    rng.uniform(0.3, 1.3, 25))]
    reached = set()
    for kind, end, H in cases:
        sol = _shoot(kind, end, H)
        ev = [k for k in range(3) if sol.t_events[k].size]
        G, S = bottom_radius(kind, end, H)
        if ev == [0]:
            y = sol.y_events[0][0]
            assert math.isclose(G, y[0], rel_tol=1e-9) and math.isclose(S, y[3], rel_tol=1e-9), \
                (kind, end, H, (G, S), y)
        else:
            assert math.isnan(G) and math.isnan(S), (kind, end, H, ev, G)
        reached.add(tuple(ev))
    assert (0,) in reached


def test_an_interrupt_during_a_shot_is_not_swallowed():
    """Ctrl-C while the Fortran integrator runs reaches the caller as KeyboardInterrupt,
    at once: an exception inside the integrator's callbacks would otherwise read as a
    failed shot, and the computation would go on (without the fix it never returns, hence
    the separate process and its time limit)."""
    import subprocess
    import sys

    code = """if 1:
        import os, signal, threading, time
        import numpy as np
        from shearzone_graph.continuum import unger_curves
        threading.Timer(0.4, os.kill, (os.getpid(), signal.SIGINT)).start()
        t0 = time.monotonic()
        try:
            unger_curves(np.linspace(0.31, 1.19, 40))     # about 7 s uninterrupted
        except KeyboardInterrupt:
            print(f"interrupted after {time.monotonic() - t0:.2f} s")
    """
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("interrupted after"), done.stdout + done.stderr
    assert float(done.stdout.split()[2]) < 2.0, done.stdout
