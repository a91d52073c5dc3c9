"""Engines against exact answers: hand-solved lattices, brute force, properties, extremes.

Every test loops over every registered engine that can serve the scene (the
registry's list, so an engine registered later is tested too): each must
return the oracle's band, site for site, and reach the known answers.
"""

import itertools
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from shearzone_graph import (EngineUnavailable, Scene, minimal_band, path_cost,
                             strength_field)
from shearzone_graph.engines import engines_for
from shearzone_graph.testing import (TIERS, band_difference, brute_force_cost, check_band,
                                     conformance,
                                     engine_bands, kit_cases, random_cases, scenes_and_fields,
                                     sized_cases)


def all_bands(scene, u):
    """Every serving engine's band, each checked to be the oracle's band."""
    bands = engine_bands(scene, u)
    assert set(bands) == set(engines_for(scene))
    return bands


def assert_all_cost(scene, u, want, rtol=1e-12):
    for e, b in all_bands(scene, u).items():
        np.testing.assert_allclose(b.cost, want, rtol=rtol, atol=0, err_msg=e)


# ---------------------------------------------------------------------------
# Hand-solved lattice. R_s = 2, H = 2, margin 1 (r = 0..3); T = target.
#
#   h=2   T9   T9   T1   T9
#   h=1   T5    4    7    2
#   h=0   T5    6    S    3        S = source (2, 0), u = 0
#         r=0  r=1  r=2  r=3
#
# Arrival rule: leaving S costs at least 2*sqrt2 (diagonal to (3,1)); from
# (3,1) the cheapest target is (2,2) at 1*sqrt2. No target is one step from S.
# So S = 3 sqrt2 along (2,0) -> (3,1) -> (2,2).
# Midpoint rule, same route: (0+2)/2 sqrt2 + (2+1)/2 sqrt2 = 2.5 sqrt2; the
# next best, (2,0)->(1,1)->(2,2), costs 2 sqrt2 + 2.5 sqrt2.
# Directed paths (moves (-1,0), (0,1), (-1,1); lattice r <= 2): arrival
# (2,0)->(2,1)->(2,2) = 7 + 1 = 8 beats (1,1)->(0,1) = 4 sqrt2 + 5 = 10.66.
# Knight moves (stencil 16) add (3,0)->(2,2) = 3 + sqrt5 = 5.24 > 3 sqrt2.
HAND = np.array([[5, 5, 9], [6, 4, 9], [0, 7, 1], [3, 2, 9]], dtype=float)


@pytest.mark.parametrize("stencil", [8, 16])
@pytest.mark.parametrize("rule,want", [("arrival", 3 * math.sqrt(2)), ("midpoint", 2.5 * math.sqrt(2))])
def test_hand_solved_free(stencil, rule, want):
    s = Scene(split_radius=2, fill_height=2, margin=1, cost_rule=rule, stencil=stencil)
    for e, b in all_bands(s, HAND).items():
        assert math.isclose(b.cost, want, rel_tol=1e-15), e
        assert b.sites.tolist() == [[2, 0], [3, 1], [2, 2]], e
        assert b.kind == "open" and b.end == (2, 2) and b.touched_wall, e


def test_hand_solved_directed():
    s = Scene(split_radius=2, fill_height=2, paths="directed", cost_rule="arrival")
    for e, b in all_bands(s, HAND[:3]).items():
        assert b.cost == 8.0 and b.sites.tolist() == [[2, 0], [2, 1], [2, 2]], e
        assert not b.touched_wall


# A forced closed band. R_s = 3, H = 2, directed, arrival rule. Strengths of
# 100 everywhere except a cheap corridor along the bottom to the axis:
#
#   h=2   T    T    T    T
#   h=1   T  100  100  100
#   h=0   T0    1    1    S
#
# Band (3,0)->(2,0)->(1,0)->axis: cost 1 + 1 + 0 = 2, closed. From (1,0) the
# axis sites (0,0) and (0,1) tie at arrival cost 0: either end is optimal.
def test_hand_solved_closed():
    u = np.full((4, 3), 100.0)
    u[:, 2] = 50.0          # the surface is a target but arriving there costs 50
    u[0, :] = 0.0
    u[1, 0] = u[2, 0] = 1.0
    for paths in ["directed", "free"]:
        s = Scene(split_radius=3, fill_height=2, paths=paths, cost_rule="arrival",
                  margin=1 if paths == "free" else None)
        uu = u if paths == "directed" else np.vstack([u, np.full((1, 3), 100.0)])
        for e, b in all_bands(s, uu).items():
            assert b.cost == 2.0 and b.kind == "closed" and b.end in [(0, 0), (0, 1)], (paths, e)
            assert b.sites[:3].tolist() == [[3, 0], [2, 0], [1, 0]] and len(b) == 4


def test_deterministic_alpha_one_by_hand():
    # alpha = 1, H = 1, directed: u = r^2 (1 - h); the surface is one step
    # up from the split point, at midpoint cost (R_s^2 + 0)/2.
    # (R_s = 1 ties with the step onto the axis, at the same cost.)
    for rs in [1, 2, 5]:
        s = Scene(split_radius=rs, fill_height=1, disorder=1.0, paths="directed")
        for e, b in all_bands(s, strength_field(s)).items():
            assert b.cost == rs * rs / 2 and (rs == 1 or b.end == (rs, 1)), e


# ---------------------------------------------------------------------------
# Brute force over every simple path on every lattice up to ~4 x 4.
def tiny_scenes():
    for rs, H, paths, rule, stencil in itertools.product(
            [1, 2, 3], [1, 2, 3], ["free", "directed"], ["midpoint", "arrival"], [8, 16]):
        margin = 1 if paths == "free" else None
        s = Scene(split_radius=rs, fill_height=H, paths=paths, cost_rule=rule, stencil=stencil,
                  margin=margin, disorder=0.0)
        if s.n_sites <= 16:
            yield s


@pytest.mark.parametrize("scene", list(tiny_scenes()), ids=lambda s: (
    f"R{s.split_radius}H{s.fill_height}{s.paths[0]}{s.cost_rule[0]}{s.stencil}"))
def test_brute_force(scene):
    rng = np.random.default_rng(scene.split_radius * 100 + scene.fill_height)
    fields = [strength_field(scene, rng) for _ in range(3)]
    fields.append(rng.integers(0, 3, scene.shape).astype(float))  # ties and zeros
    for u in fields:
        assert_all_cost(scene, u, brute_force_cost(scene, u), rtol=1e-12)


# ---------------------------------------------------------------------------
# Properties.
@settings(max_examples=200)
@given(scenes_and_fields())
def test_all_engines_agree(case):
    scene, u = case
    bands = all_bands(scene, u)
    ref = bands["scipy"].cost
    for e, b in bands.items():
        np.testing.assert_allclose(b.cost, ref, rtol=1e-12, atol=0, err_msg=e)


@given(scenes_and_fields(), st.integers(-60, 60))
def test_power_of_two_scaling_is_exact(case, k):
    scene, u = case
    c = 2.0 ** k
    # exact only while every weight and sum stays a normal float: a strength near the
    # smallest normal scaled down (8.9e-308 * 2**-54) loses bits as a subnormal
    live = u[u > 0]
    tiny = np.finfo(float).tiny
    assume(live.size == 0 or (live.min() * min(c, 1.0) / 4 >= tiny
                              and live.max() * max(c, 1.0) * 4 * u.size < np.finfo(float).max))
    for e in engines_for(scene):
        b = minimal_band(scene, u, e)
        b2 = minimal_band(scene, u * c, e)
        assert b2.cost == b.cost * c, e
        # scaling by a power of two keeps every tie: the band itself must not move
        assert np.array_equal(b2.sites, b.sites) and b2.tied_ends == b.tied_ends, e


@given(scenes_and_fields(), st.data())
def test_raising_off_band_keeps_cost_lowering_never_raises(case, data):
    scene, u = case
    b = minimal_band(scene, u, "scipy")
    on = np.zeros(scene.shape, dtype=bool)
    on[b.sites[:, 0], b.sites[:, 1]] = True
    r = data.draw(st.integers(0, scene.shape[0] - 1))
    h = data.draw(st.integers(0, scene.shape[1] - 1))
    f = data.draw(st.floats(0.0, 10.0))
    v = u.copy()
    if on[r, h]:
        v[r, h] = u[r, h] * min(f, 1.0)            # lowering a band site
        assert minimal_band(scene, v, "scipy").cost <= b.cost
    else:
        v[r, h] = u[r, h] * (1 + f)                # raising a site off the band
        assert minimal_band(scene, v, "scipy").cost == pytest.approx(b.cost, rel=1e-12, abs=0)
    w = u.copy()
    w[r, h] *= min(f, 1.0)
    for e in engines_for(scene):
        assert minimal_band(scene, w, e).cost <= b.cost * (1 + 1e-12)


@given(scenes_and_fields(paths="free"))
def test_free_le_directed_and_16_le_8(case):
    scene, u = case
    directed = scene.replace(paths="directed", margin=None, outer_radius=None)
    ud = u[: directed.shape[0]]
    assert minimal_band(scene, u).cost <= minimal_band(directed, ud).cost * (1 + 1e-12)
    s8, s16 = scene.replace(stencil=8), scene.replace(stencil=16)
    assert minimal_band(s16, u).cost <= minimal_band(s8, u).cost * (1 + 1e-12)


def test_conformance_kit_reports_worst_disagreement():
    cases = random_cases(n=60, rng=3, paths="directed")
    rep = conformance("dag", cases)
    assert rep.ok and rep.n_cases == 60 and rep.worst_rel <= 1e-12
    # A broken engine (cost off by 1% + 1) must be caught.
    def bad(s, u):
        b = minimal_band(s, u)
        return type(b)(b.sites, b.cost * 1.01 + 1.0, b.kind, b.end, b.touched_wall)

    rep = conformance(bad, cases[:5])
    assert not rep.ok and len(rep.failures) == 5


def test_conformance_rejects_a_tie_broken_the_other_way():
    """Equal cost is not enough: an engine that ends on another tied target fails."""
    s = Scene(split_radius=8, fill_height=4, cost_rule="arrival")
    cases = [(s, strength_field(s, rng=i)) for i in range(6)]

    def other_side(scene, u):
        b = minimal_band(scene, u)
        alt = b.tied_ends[-1]
        return type(b)(b.with_end(alt), b.cost, "closed" if alt[0] == 0 else "open", alt,
                       b.touched_wall, "other-side", b.tied_ends)

    rep = conformance(other_side, cases)
    assert len(rep.failures) == len(cases), rep.failures
    assert all("tie broken differently" in msg for _, msg in rep.failures)


def test_check_band_catches_defects():
    s = Scene(split_radius=4, fill_height=3)
    u = strength_field(s, rng=0)
    b = minimal_band(s, u)
    T = type(b)
    with pytest.raises(AssertionError, match="source"):
        check_band(s, u, T(b.sites[1:], b.cost, b.kind, b.end, False))
    with pytest.raises(AssertionError, match="re-summed"):
        check_band(s, u, T(b.sites, b.cost + 1, b.kind, b.end, False))
    jump = np.array([[4, 0], [4, 3]])
    with pytest.raises(AssertionError, match="allowed move"):
        check_band(s, u, T(jump, b.cost, "open", (4, 3), False))
    with pytest.raises(AssertionError, match="kind"):
        check_band(s, u, T(b.sites, b.cost, "closed" if b.kind == "open" else "open", b.end, False))
    through = np.array([[4, 0], [4, 1], [4, 2], [4, 3], [3, 3]])  # continues past the surface
    with pytest.raises(AssertionError, match="absorb"):
        check_band(s, u, T(through, path_cost(s, u, through), "open", (3, 3), False))


def test_dag_refuses_free_scene():
    s = Scene(split_radius=4, fill_height=3)
    with pytest.raises(EngineUnavailable, match="directed"):
        minimal_band(s, strength_field(s, rng=0), "dag")
    with pytest.raises(ValueError, match="engine must be one of"):
        minimal_band(s, strength_field(s, rng=0), "fortran")


# ---------------------------------------------------------------------------
# Extremes.
@pytest.mark.parametrize("paths", ["free", "directed"])
def test_extremes_small(paths):
    rng = np.random.default_rng(7)
    cases = [Scene(split_radius=2, fill_height=1, paths=paths),
             Scene(split_radius=1, fill_height=1, paths=paths),
             Scene(split_radius=2, fill_height=5, paths=paths, stencil=16)]
    for s in cases:
        u = strength_field(s, rng)
        all_bands(s, u)
        # strengths spanning 1e-300 .. 1e300
        wide = 10.0 ** rng.uniform(-300, 300, s.shape)
        for b in all_bands(s, wide).values():
            assert np.isfinite(b.cost)
        # a whole row of zeros
        z = u.copy()
        z[:, 0] = 0.0
        assert_all_cost(s, z, minimal_band(s, z).cost)


def test_alpha_one_same_band_every_time():
    s = Scene(split_radius=30, fill_height=20, disorder=1.0)
    bands = [minimal_band(s, strength_field(s, rng=seed)) for seed in range(4)]
    assert all(np.array_equal(b.sites, bands[0].sites) and b.cost == bands[0].cost for b in bands)


@pytest.mark.slow
def test_large_lattice_solve(full):
    rs = 2000 if full else 600
    for paths in ["free", "directed"]:
        s = Scene(split_radius=rs, fill_height=3 * rs // 4, disorder=0.43, paths=paths)
        u = strength_field(s, rng=11)
        b = minimal_band(s, u)
        check_band(s, u, b, rtol=1e-11)
        if paths == "directed":
            d = minimal_band(s, u, "dag")
            check_band(s, u, d, rtol=1e-11)
            np.testing.assert_allclose(d.cost, b.cost, rtol=1e-12)


# ---------------------------------------------------------------------------
# The sizes engines run at: the default scene's lattice (R_s = 60, H = 30, every variant)
# and R_s = 150, on every engine under test.
@pytest.mark.parametrize("case", sized_cases(TIERS["default"], rng=31),
                         ids=lambda c: f"R{c[0].split_radius}{c[0].paths[0]}"
                                       f"{c[0].cost_rule[0]}{c[0].stencil}")
def test_real_sizes_give_the_oracle_band(case):
    scene, u = case
    all_bands(scene, u)


def test_an_engine_that_fails_on_large_lattices_fails_the_default_tier(monkeypatch):
    """The kit's default tier reaches the sizes engines run at: an engine that raises on
    any lattice over 2000 nodes (so on the default scene) passes the quick tier and fails
    the default one, on every case over that size."""
    from shearzone_graph.engines import ForwardField, register_engine, registry
    from shearzone_graph.engines.scipy_engine import ScipyEngine

    class SmallOnly(ScipyEngine):
        name = "small-only"

        def compute(self, graph):
            if graph.n_nodes > 2000:
                raise MemoryError(f"cannot hold {graph.n_nodes} nodes")
            return ForwardField(super().compute(graph).D)

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    register_engine("small-only", SmallOnly)
    assert conformance("small-only", kit_cases("quick")).ok
    cases = kit_cases("default")
    rep = conformance("small-only")                  # the default tier
    big = {i for i, (s, _) in enumerate(cases) if s.n_sites + 1 > 2000}
    assert not rep.ok and big and {i for i, _ in rep.failures} == big
    assert all("MemoryError" in msg and "sites" in msg for _, msg in rep.failures)


def _corruptions(s, u, b):
    """Bands that break one rule each (validity and rules 1-4), with the rule each breaks."""
    T = type(b)
    alt = b.tied_ends[-1] if len(b.tied_ends) > 1 else None
    yield "start", T(b.sites[1:], b.cost, b.kind, b.end, False, "bad", b.tied_ends)
    yield "cost", T(b.sites, b.cost + 1, b.kind, b.end, False, "bad", b.tied_ends)
    jump = np.array([[4, 0], [4, 3]])
    yield "moves", T(jump, b.cost, "open", (4, 3), False, "bad", ((4, 3),))
    yield "kind", T(b.sites, b.cost, "closed" if b.kind == "open" else "open", b.end, False,
                    "bad", b.tied_ends)
    through = np.array([[4, 0], [4, 1], [4, 2], [4, 3], [3, 3]])
    yield "absorb", T(through, path_cost(s, u, through), "open", (3, 3), False, "bad", ((3, 3),))
    yield "tied", T(b.sites, b.cost, b.kind, b.end, False, "bad", ((0, 0),))
    if alt is not None:
        yield "end", T(b.with_end(alt), b.cost, "closed" if alt[0] == 0 else "open", alt,
                       b.touched_wall, "bad", b.tied_ends)


def test_every_check_message_names_the_rule_both_bands_and_both_costs():
    from shearzone_graph.testing import RULES, describe_band

    s = Scene(split_radius=4, fill_height=3, cost_rule="arrival")
    u = strength_field(s, rng=0)
    ref = minimal_band(s, u)
    assert len(ref.tied_ends) > 1           # the arrival rule ties at the final step
    seen = set()
    for rule, bad in _corruptions(s, u, ref):
        with pytest.raises(AssertionError) as err:
            check_band(s, u, bad, reference=ref)
        msg = str(err.value)
        assert msg.startswith(RULES[rule] + ": "), (rule, msg)
        assert describe_band(bad) in msg, (rule, msg)            # the band and its cost
        assert describe_band(ref, "the reference") in msg, (rule, msg)   # and the reference's
        assert repr(float(bad.cost)) in msg and repr(float(ref.cost)) in msg
        seen.add(rule)
    assert seen == {"start", "cost", "moves", "kind", "absorb", "tied", "end"}
    # a valid band that is not the reference band: named by the rule it breaks, both bands
    # with their costs
    other = next(b for r, b in _corruptions(s, u, ref) if r == "end")
    other = type(other)(other.sites, other.cost, other.kind, other.end, other.touched_wall,
                        "bad", (other.end,))
    why = band_difference(ref, other)
    assert why.startswith(RULES["end"]) and "tie broken differently" in why
    assert describe_band(other) in why and describe_band(ref, "the reference") in why


def test_hypothesis_cases_show_their_scene():
    """A failing property's report shows the scene in full, not ``(s, array(...))``."""
    from hypothesis import given, settings
    from shearzone_graph.testing import SceneCase

    @settings(max_examples=30, database=None, derandomize=True)
    @given(scenes_and_fields())
    def prop(case):
        assert case.scene.split_radius < 3

    with pytest.raises(AssertionError) as err:
        prop()
    report = "\n".join(getattr(err.value, "__notes__", []))
    assert "case=SceneCase(R_s = 3, H = " in report and "scene=Scene(split_radius=3" in report, \
        report
    c = SceneCase(Scene(split_radius=2, fill_height=1), np.zeros((4, 2)))
    scene, u = c                               # still a (scene, strength) pair
    assert scene is c.scene and u is c.strength and "R_s = 2, H = 1" in repr(c)
