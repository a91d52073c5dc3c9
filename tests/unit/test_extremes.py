"""The whole pipeline at the corners: tiny and huge lattices, alpha at 0 and 1, extreme scales.

Scene -> minimal_band on every engine that serves the scene -> simulate -> fits.
Every case either gives finite results whose invariants hold (``check_band``,
omega in [0, 1], a fit status) or a clear error naming the limit. The limits
themselves are listed in ``docs/limits.md``.
"""

import itertools
import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from shearzone_graph import (Scene, available_engines, get_engine, minimal_band,
                             path_cost, simulate, strength_field)
from shearzone_graph.fits import fit_profile
from shearzone_graph.testing import brute_force_cost, check_band, engine_bands, scenes

ALPHAS = (0.0, 1e-12, 1.0 - 1e-12, 1.0)
FIT_STATUSES = {"ok", "no_open_bands", "no_closed_bands", "narrower_than_lattice", "at_boundary",
                "fit_failed"}
EPS = np.finfo(float).eps


def serving(scene):
    """Every registered engine that can serve ``scene``, plus 'auto'."""
    names = [e for e in available_engines() if e != "auto"]
    return [e for e in names if get_engine(e).unsupported(scene) is None] + ["auto"]


def all_bands(scene, u, rtol=1e-12):
    """The band on every serving engine and 'auto': each the oracle's band, site for site."""
    out = engine_bands(scene, u, rtol=rtol)
    out["auto"] = minimal_band(scene, u, "auto")
    check_band(scene, u, out["auto"], rtol=rtol, reference=out["scipy"])
    return out


def check_result(res):
    """Invariants of a SimulationResult: finite omega in [0, 1], fits with a status."""
    sc = res.scene
    assert res.omega.shape == sc.shape and np.all(np.isfinite(res.omega))
    assert 0.0 <= res.omega.min() and res.omega.max() <= 1.0
    # a rotating bottom site is inner (1) or on the band (1/2), never outer
    assert np.all(res.omega[: sc.split_radius, 0] >= 0.5)
    assert 0.0 <= res.m <= 1.0
    for fit in (res.surface, res.axis):
        assert fit.status in FIT_STATUSES
        if fit.reason:  # an impossible number withheld (a centre or width off the lattice)
            assert np.isnan(fit.width)
        elif fit.status in ("ok", "at_boundary"):
            assert np.isfinite(fit.position) and np.isfinite(fit.width) and fit.width >= 1.0
        elif fit.status in ("no_open_bands", "no_closed_bands", "fit_failed"):
            assert np.isnan(fit.position) and np.isnan(fit.width)
        else:  # narrower than the lattice: a position, no width
            assert np.isnan(fit.width) and np.isfinite(fit.position)
    if res.surface.status == "no_open_bands":
        assert res.m == 0.0
    if res.axis.status == "no_closed_bands":
        assert res.m == 1.0


def run_quiet(scene, bands, engine="auto", seed=1):
    # No warning may leak out of the pipeline (an OptimizeWarning did at H = 1).
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = simulate(scene, bands=bands, engine=engine, rng=seed, progress=False)
    check_result(res)
    return res


# --- tiny lattices, alpha at both ends --------------------------------------------------------
TINY = list(itertools.product(ALPHAS, (1, 2, 3), (2, 3), ("free", "directed")))


@pytest.mark.parametrize("alpha, H, R_s, paths", TINY)
def test_tiny_lattices_whole_pipeline(alpha, H, R_s, paths):
    s = Scene(R_s, H, alpha, paths=paths)
    u = strength_field(s, rng=7)
    bands = all_bands(s, u)
    # tiny lattices have an independent oracle: every simple path
    if s.n_sites <= 16:
        np.testing.assert_allclose(bands["scipy"].cost, brute_force_cost(s, u), rtol=1e-12)
    res = run_quiet(s, bands=40)
    if alpha == 1.0:
        assert res.bands == 1 and res.deterministic and res.m_err == 0.0


@pytest.mark.parametrize("R_s, H", [(100, 1), (300, 3), (2, 10), (3, 15)],
                         ids=["ratio0.01-100", "ratio0.01-300", "ratio5-2", "ratio5-3"])
@pytest.mark.parametrize("alpha", (0.0, 1.0))
@pytest.mark.parametrize("paths", ("free", "directed"))
def test_height_ratio_extremes(R_s, H, alpha, paths):
    s = Scene(R_s, H, alpha, paths=paths)
    all_bands(s, strength_field(s, rng=3))
    res = run_quiet(s, bands=30)
    if H / R_s >= 5:
        # far above the transition: every band closes, at the axis
        assert res.m == 0.0 and res.surface.status == "no_open_bands"
    if H == 1:
        # one layer: the band cannot be resolved as a width
        assert res.surface.status == "narrower_than_lattice"


def test_sub_lattice_width_is_not_reported_as_a_number():
    # profile 1, 1, 0.5 (H = 1, directed): the fit's width 0.22 used to come
    # out with status at_boundary and error 0, a number below one site
    f = fit_profile(np.arange(3.0), np.array([1.0, 1.0, 0.5]))
    assert f.status == "narrower_than_lattice" and np.isnan(f.width)
    f = fit_profile(np.arange(3.0), np.array([0.5, 0.0, 0.0]), kind="axis")
    assert f.status == "narrower_than_lattice" and np.isnan(f.width)


# --- scale: strengths times 2**-900 and 2**900 ----------------------------------------------
SCALES = (2.0 ** -900, 2.0 ** 900)


@pytest.mark.parametrize("alpha, H, R_s, paths",
                         [c for c in TINY if c[0] in (0.0, 1.0)]
                         + [(0.5, 40, 60, "free"), (0.5, 40, 60, "directed")])
def test_scaling_by_powers_of_two_is_exact(alpha, H, R_s, paths):
    s = Scene(R_s, H, alpha, paths=paths)
    u = strength_field(s, rng=11)
    base = all_bands(s, u)
    for c in SCALES:
        scaled = all_bands(s, u * c)
        for e, b in scaled.items():
            # a power of two commutes with every rounding: same band, cost times c exactly
            assert b.cost == base[e].cost * c, (e, c)
            np.testing.assert_array_equal(b.sites, base[e].sites, err_msg=e)


def test_overflowing_costs_are_refused_by_every_engine():
    for paths in ("free", "directed"):
        s = Scene(4, 3, 0.5, paths=paths)
        u = np.full(s.shape, 1.7e308)  # finite strengths, but no band cost is
        for e in serving(s):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)  # numpy's own overflow notice
                with pytest.raises(RuntimeError, match="overflowed"):
                    minimal_band(s, u, e)


def test_subnormal_strengths_lose_digits_only_in_absolute_terms():
    """Below 2**-1021 halved strengths are subnormal: the cost's absolute error is
    a few multiples of 2**-1074 per step (5e-324 everywhere gives a cost of 0),
    the band is still valid and every engine agrees."""
    for paths in ("free", "directed"):
        s = Scene(4, 3, 0.5, paths=paths)
        u = np.where(strength_field(s, rng=0) > 0, 5e-324, 0.0)
        bands = all_bands(s, u)
        tiny = 2.0 ** -1074
        for b in bands.values():
            exact = float(np.sum(np.hypot(*np.diff(b.sites, axis=0).T))) * 5e-324
            assert abs(b.cost - exact) <= 4 * len(b) * tiny


# --- large lattices: no cancellation ----------------------------------------------------------
@pytest.mark.slow
def test_large_lattice_costs_without_cancellation(full):
    R_s = 2000 if full else 600
    s = Scene(R_s, R_s // 2, 0.5, paths="directed")
    u = strength_field(s, rng=2000)
    ref = minimal_band(s, u, "scipy")
    for e in ("dag", "dag-numba"):
        if get_engine(e).unsupported(s):
            continue
        b = minimal_band(s, u, e)
        # each value is one addition to its predecessor's: the error is a few
        # ulps per step, never the loss of digits that differences would cause
        tol = 4 * len(b) * EPS
        resum = path_cost(s, u, b.sites)
        np.testing.assert_allclose(b.cost, resum, rtol=tol, atol=0, err_msg=e)
        np.testing.assert_allclose(b.cost, ref.cost, rtol=tol, atol=0, err_msg=e)
        check_band(s, u, b, rtol=tol)
        scaled = minimal_band(s, u * 2.0 ** 900, e)
        assert scaled.cost == b.cost * 2.0 ** 900
    res = run_quiet(s, bands=3)
    assert res.engine in ("dag-numba", "dag")


@pytest.mark.slow
def test_large_free_lattice_agrees_with_the_oracle(full):
    R_s = 2000 if full else 300
    s = Scene(R_s, R_s // 2, 0.0)
    u = strength_field(s, rng=5)
    ref = minimal_band(s, u, "scipy")
    tol = 4 * len(ref) * EPS
    np.testing.assert_allclose(ref.cost, path_cost(s, u, ref.sites), rtol=tol, atol=0)
    for e in serving(s):
        b = minimal_band(s, u, e)
        check_band(s, u, b, rtol=tol)
        np.testing.assert_allclose(b.cost, ref.cost, rtol=tol, atol=0, err_msg=e)


def test_oversized_lattice_is_refused_naming_the_limit():
    from shearzone_graph import Simulation

    with pytest.raises(ValueError, match="GiB allowed"):
        Simulation(Scene(20_000, 10_000))
    with pytest.raises(ValueError, match="margin=1000000000"):
        Simulation(Scene(10, 5, margin=1_000_000_000))


# --- ties -------------------------------------------------------------------------------------
def test_ties_at_alpha_one_are_optimal_on_every_engine():
    for R_s, H, paths, stencil in itertools.product((2, 5, 12), (1, 3, 8), ("free", "directed"),
                                                    (8, 16)):
        s = Scene(R_s, H, 1.0, paths=paths, stencil=stencil)
        all_bands(s, strength_field(s))


@settings(max_examples=60, deadline=None)
@given(scenes(max_radius=5, max_height=4).flatmap(
    lambda s: hnp.arrays(np.int64, s.shape, elements=st.integers(0, 2)).map(
        lambda a: (s, a.astype(np.float64)))))
def test_many_equal_strengths_give_optimal_valid_bands(case):
    s, u = case
    bands = all_bands(s, u)
    if s.n_sites <= 16:
        np.testing.assert_allclose(bands["scipy"].cost, brute_force_cost(s, u), rtol=1e-12)


@pytest.mark.parametrize("paths", ["free", "directed"])
@pytest.mark.parametrize("R_s, H", [(4, 3), (7, 2), (3, 6)])
def test_band_rule_on_all_zero_and_target_tie_fields(R_s, H, paths):
    """docs/model.md's band rule on fields where everything ties, on every engine."""
    s = Scene(R_s, H, 0.5, paths=paths)
    u = np.zeros(s.shape)
    # every path costs 0: the end is the smallest-numbered target, (0, 0); back
    # from it, the fewest steps from the split point: the bottom row
    for e, b in all_bands(s, u).items():
        assert b.sites.tolist() == [[r, 0] for r in range(R_s, -1, -1)], e
        assert b.cost == 0.0
    # a tie between two zero-cost routes, one to the axis and one up the column r = R_s
    u = np.ones(s.shape)
    u[:, 0] = 0.0
    u[R_s, :] = 0.0
    for e, b in all_bands(s, u).items():
        assert b.end == (0, 0), e
