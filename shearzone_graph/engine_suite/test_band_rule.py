"""One band per field: the rule of docs/model.md on exact ties, and ensembles equal on every engine.

Every registered engine that serves a scene must return the oracle's band,
site for site (so a new engine is tested by registering it); then a run's
ensemble is a function of the seed alone, whatever the engine.
"""

import math
import os

import numpy as np
import pytest

from shearzone_graph import Scene, Simulation, strength_field
from shearzone_graph.engines import engines_for, get_engine
from shearzone_graph.engines.registry import TEST_ENGINE_ENV
from shearzone_graph.testing import engine_bands

VARIANTS = [dict(paths=p, cost_rule=c, stencil=s) for p in ("free", "directed")
            for c in ("midpoint", "arrival") for s in (8, 16)]
IDS = [f"{v['paths']}-{v['cost_rule']}-{v['stencil']}" for v in VARIANTS]


# --- the rule on hand-made ties ---------------------------------------------------------------
def test_arrival_rule_final_step_ties_three_ways():
    # Under the arrival rule every arc into a target weighs u_target dl = 0, so from the
    # exit site (r, H-1) the three surface sites above it tie. The band ends on the
    # smallest-numbered one (smallest r), and all three are its tied ends.
    s = Scene(split_radius=6, fill_height=3, margin=3, cost_rule="arrival")
    u = np.full(s.shape, 100.0)
    u[s.target_mask()] = 0.0
    u[6, 1] = u[6, 2] = 1.0          # the cheap way up: (6,0) -> (6,1) -> (6,2) -> surface
    for e, b in engine_bands(s, u).items():
        assert b.exit_site == (6, 2), e
        assert b.tied_ends == ((5, 3), (6, 3), (7, 3)), e
        assert b.end == (5, 3) and b.cost == 2.0, e


def test_knight_moves_tie_symmetrically_under_the_midpoint_rule():
    # 16-stencil: from (r, H-2) the knight moves to (r-1, H) and (r+1, H) both cost
    # u(r, H-2)/2 * sqrt(5), cheaper than going through the costly row H-1.
    s = Scene(split_radius=5, fill_height=4, margin=3, stencil=16)
    u = np.full(s.shape, 1000.0)
    u[s.target_mask()] = 0.0
    u[5, 0] = 0.0                     # the split point
    u[5, 1] = u[5, 2] = 1.0
    for e, b in engine_bands(s, u).items():
        assert b.exit_site == (5, 2) and b.tied_ends == ((4, 4), (6, 4)), e
        assert b.end == (4, 4), e
        assert b.cost == pytest.approx(0.5 + 1.0 + 0.5 * math.sqrt(5), rel=1e-15)


def test_reverse_engine_falls_back_on_a_tie_before_the_final_step():
    # two mirror-image routes of equal cost: a tie in the body, which the incremental
    # engine cannot settle from its costs-to-go; it must defer to the rule's procedure
    s = Scene(split_radius=4, fill_height=2, margin=4)
    u = np.full(s.shape, 50.0)
    u[s.target_mask()] = 0.0
    u[3, 1] = u[5, 1] = 1.0           # (4,0) -> (3,1) or (5,1), then straight up
    from shearzone_graph import RadialCutGraph
    from shearzone_graph.engines._numba import numba_missing

    bands = engine_bands(s, u)
    assert bands["scipy"].sites.tolist() == [[4, 0], [3, 1], [3, 2]]
    why = numba_missing()
    if why:
        pytest.skip(f"the incremental engine is not there: {why}")
    under_test = os.environ.get(TEST_ENGINE_ENV)
    if under_test and under_test != "incremental":
        pytest.skip(f"{TEST_ENGINE_ENV}={under_test}: the incremental engine is not under test")
    assert "incremental" in bands, "numba is installed, so the incremental engine serves this scene"
    eng = get_engine("incremental")
    b = eng.solve(RadialCutGraph(s, u))
    assert eng.stats["tie_fallback"] and b.sites.tolist() == [[4, 0], [3, 1], [3, 2]]


def test_random_fields_of_every_variant_give_the_oracle_band():
    rng = np.random.default_rng(2024)
    n_tied = 0
    for v in VARIANTS:
        for alpha in (0.0, 0.5, 1.0):
            s = Scene(split_radius=16, fill_height=9, disorder=alpha, **v)
            for _ in range(6):
                bands = engine_bands(s, strength_field(s, rng))
                n_tied += len(bands["scipy"].tied_ends) > 1
    assert n_tied > 0      # the arrival variants tie at the final step on every field


# --- ensembles ------------------------------------------------------------------------------
@pytest.mark.parametrize("variant", VARIANTS, ids=IDS)
def test_ensemble_is_identical_on_every_engine(variant):
    """One seed, every engine that serves the scene: the same R_c, W, h_top, W_c and m, exactly."""
    s = Scene(split_radius=10, fill_height=7, disorder=0.5, **variant)
    out = {}
    for e in engines_for(s):
        sim = Simulation(s, engine=e, rng=11)
        sim.run(150, progress=False)
        out[e] = sim.result()
    ref = out["scipy"]
    for e, res in out.items():
        np.testing.assert_array_equal(res.omega, ref.omega, err_msg=e)
        np.testing.assert_array_equal(res.costs, ref.costs, err_msg=e)
        for k in ("R_c", "W", "h_top", "W_c", "m", "m_err", "R_c_err", "W_err"):
            a, b = res.summary()[k], ref.summary()[k]
            assert (a == b) or (np.isnan(a) and np.isnan(b)), (e, k, a, b)


def test_tie_conventions_differ_only_where_ties_are():
    s = Scene(split_radius=10, fill_height=6, disorder=0.5, cost_rule="arrival")
    a = Simulation(s, rng=3, ties="share")
    b = Simulation(s, rng=3, ties="canonical")
    a.run(100, progress=False)
    b.run(100, progress=False)
    # the same bands (the convention changes only what is counted) ...
    assert a.series["cost"] == b.series["cost"]
    # ... but a one-sided count moves the surface profile inward
    ra, rb = a.result(), b.result()
    assert ra.surface.position > rb.surface.position
    with pytest.raises(ValueError, match="ties"):
        Simulation(s, ties="left")


def test_goal_directed_fallback_gives_the_reference_band():
    """The reverse engine's fallback: forward costs found by a search directed by its field.

    On fields full of exact ties (small integer strengths, alpha = 1) the kept
    values are the full Dijkstra's, bit for bit, and the band from them is the
    reference band; a field claiming nothing (``exact_below = 0``) gives the same.
    """
    pytest.importorskip("numba")
    from shearzone_graph import RadialCutGraph
    from shearzone_graph import band_rule as C

    rng = np.random.default_rng(5)
    n_fallback = 0
    for v in VARIANTS:
        for kind in ("integers", "alpha1", "alpha0"):
            s = Scene(split_radius=14, fill_height=9, disorder=1.0 if kind == "alpha1" else 0.0,
                      **v)
            for _ in range(3):
                if kind == "integers":
                    u = rng.integers(0, 3, s.shape).astype(float)
                    u[s.target_mask()] = 0.0
                else:
                    u = strength_field(s, rng)
                g = RadialCutGraph(s, u)
                eng = get_engine("incremental")
                field = eng.compute(g)
                want = C.reference_band(g, "incremental")
                full = C.forward_costs(g)
                for below in (field.exact_below, 0.0):
                    F = C.near_forward_costs(g, field.D, below)
                    kept = np.isfinite(F)
                    np.testing.assert_array_equal(F[kept], full[kept])
                    got = C.canonical_from_forward(g, F, "incremental")
                    assert got.sites.tolist() == want.sites.tolist(), (v, kind)
                    assert (got.cost, got.tied_ends) == (want.cost, want.tied_ends)
                band, fell_back = C.band_from_field(g, field, "incremental")
                n_fallback += fell_back
                assert band.sites.tolist() == want.sites.tolist() and band.cost == want.cost
    assert n_fallback > 0
