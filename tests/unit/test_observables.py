"""One band's omega field: the directed row rule against the flood fill, and the fits."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from shearzone_graph import Scene, fit_profile, minimal_band, strength_field
from shearzone_graph.fits import erf_profile, fit_profile_blocks
from shearzone_graph.observables import band_omega2, band_omega2_directed, band_omega2_flood
from shearzone_graph.observables import BlockAccumulator
from shearzone_graph.testing import scenes_and_fields


def _scene(**fields) -> Scene:
    """A Scene from drawn fields; a margin drawn for directed paths is dropped (it shapes the
    free lattice only, and a directed Scene refuses it)."""
    if fields.get("paths") == "directed":
        fields["margin"] = None
    return Scene(**fields)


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


# |fit - truth| / (jackknife error over 16 blocks) is Student-t with 15 degrees of freedom,
# not normal: P(|t| > 5) = 1.6e-4, so 200 checks per run failed ~3% of runs. The bound is
# the t quantile for a 1e-6 two-sided false alarm per check.
T15_BOUND = 7.90


@settings(derandomize=True)   # a fixed set of examples: the same verdict on every run
@given(st.floats(1.0, 25.0), st.floats(1.2, 6.0), st.integers(0, 2**31))
def test_fit_recovers_synthetic_erf(offset, width, seed):
    """Blocks of step profiles whose steps are N(center, width/sqrt2): the mean is the erf.

    The jackknife error must cover the truth: |fit - truth| < T15_BOUND err (+ a
    small model allowance for the lattice sampling of the step).
    """
    center = 3 * width + offset          # clear of the axis: a zone at x = 0 is "at_boundary"
    rng = np.random.default_rng(seed)
    x = np.arange(0, 60.0)
    ends = rng.normal(center, width / np.sqrt(2), (16, 400))
    blocks = (x[None, None, :] < ends[:, :, None]).mean(axis=1)
    f = fit_profile_blocks(x, blocks)
    assert f.status == "ok", f
    assert abs(f.position - center) < T15_BOUND * f.position_err + 0.02
    assert abs(f.width - width) < T15_BOUND * f.width_err + 0.02


def test_erf_fit_is_the_least_squares_fit_curve_fit_finds():
    """The package's own Levenberg-Marquardt (no scipy.optimize import) against
    ``scipy.optimize.curve_fit`` on the same start, through ``fit_profile``: 250 profiles of
    band fractions (binomial counts of an erf, 50 to 10^4 bands, centres anywhere on the
    lattice, surface and axis). Every status and every withheld number is the same, and where both
    give numbers they agree to 1e-3 of their error bar (the two stop at their own
    tolerances; a profile narrower than the lattice is a step, whose fit runs down a flat
    valley towards zero width: there the jump's position agrees to 0.05 site); the sum of
    squares is no higher than curve_fit's."""
    import warnings

    from scipy.optimize import OptimizeWarning, curve_fit

    from shearzone_graph import fits

    def by_curve_fit(x, y, p0):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", OptimizeWarning)
            return curve_fit(erf_profile, x, y, p0=p0, maxfev=5000)

    rng = np.random.default_rng(11)
    compared = fitted = 0
    for _ in range(250):
        n = int(rng.integers(3, 150))
        x = np.arange(float(n))
        truth = erf_profile(x, rng.uniform(-0.1 * n, 1.1 * n), rng.uniform(0.3, 0.5 * n))
        bands = int(rng.choice([50, 200, 1000, 10000]))
        y = rng.binomial(bands, truth) / bands
        kind = str(rng.choice(["surface", "axis"]))
        ours = fit_profile(x, y, kind)
        p_ours = fits.least_squares_erf(x, y, fits._initial(x, y))[0] if ours.status not in (
            "no_open_bands", "no_closed_bands", "narrower_than_lattice") else None
        real = fits.least_squares_erf
        try:
            fits.least_squares_erf = by_curve_fit
            ref = fit_profile(x, y, kind)
        finally:
            fits.least_squares_erf = real
        assert ours.status == ref.status and ours.reason.split(" = ")[0] == ref.reason.split(
            " = ")[0], (ours, ref)
        for a, b, ea in ((ours.position, ref.position, ref.position_err),
                         (ours.width, ref.width, ref.width_err)):
            assert np.isnan(a) == np.isnan(b), (ours, ref)
            if np.isfinite(a) and ours.status == "narrower_than_lattice":
                assert abs(a - b) <= 0.05, (ours, ref)
            elif np.isfinite(a):
                fitted += 1
                assert abs(a - b) <= 1e-3 * ea + 1e-9 * abs(b), (ours, ref)
        if p_ours is not None:
            compared += 1
            p_ref = by_curve_fit(x, y, fits._initial(x, y))[0]
            s_ours, s_ref = (float(np.sum((erf_profile(x, *p) - y) ** 2)) for p in (p_ours, p_ref))
            assert s_ours <= s_ref * (1 + 1e-9) + n * fits._EXACT_RMS ** 2, (s_ours, s_ref)
    assert compared > 180 and fitted > 300     # most cases are fitted: the check has teeth


def test_erf_fit_refuses_what_it_cannot_fit():
    from shearzone_graph.fits import least_squares_erf

    with pytest.raises(ValueError, match="two points"):
        least_squares_erf([1.0], [0.5], (1.0, 1.0))
    with pytest.raises(ValueError, match="finite"):
        least_squares_erf([0.0, 1.0, 2.0], [1.0, np.nan, 0.0], (1.0, 1.0))
    p, cov = least_squares_erf([0.0, 1.0], [0.9, 0.1], (0.5, 1.0))  # two points: no error
    assert np.all(np.isinf(cov)) and abs(p[0] - 0.5) < 1e-9
    # a flat profile has its least squares at infinity: the fit stops far away, and the
    # numbers are withheld with the reason (as curve_fit's were), not a failed fit
    flat = fit_profile(np.arange(2.0), np.array([0.1, 0.1]))
    assert flat.status == "at_boundary" and np.isnan(flat.position), flat
    assert flat.reason.startswith("fitted R_c = ") and "outside the lattice" in flat.reason
    # a jump on the lattice's edge, to rounding, is on the lattice
    edge = fit_profile(np.arange(2.0), np.array([0.5, 0.0]))
    assert edge.status == "narrower_than_lattice" and abs(edge.position) < 1e-6, edge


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


# --- the O(band length) accumulation against the flood fill --------------------------------
def _engine_names():
    """Every registered engine (the numba ones load on import of the package)."""
    import shearzone_graph.engines as eng

    names = getattr(eng, "registered", None)
    names = names() if callable(names) else [n for n in eng.available_engines() if n != "auto"]
    return [n for n in names if n != "networkx"]    # networkx: the same oracle, only slower


def _bands_of_every_engine(scene, u):
    from shearzone_graph.engines import get_engine

    for name in _engine_names():
        eng = get_engine(name, scene)
        if eng.unsupported(scene) is None:
            yield name, minimal_band(scene, u, name)


def _accumulated(scene, paths_and_weights, fields=("omega", "occurrence")):
    w = sum(k for _, k in paths_and_weights)
    acc = BlockAccumulator(scene, fields, band_weight=w)
    for p, k in paths_and_weights:
        acc.add_band(p, k)
    acc.close_band()
    return acc


def _one_band_omega2(scene, sites):
    acc = _accumulated(scene, [(sites, 1)], fields=("omega",))
    (blk,), (n,), _ = acc.blocks("omega")
    assert n == 1
    return blk


@settings(max_examples=150, deadline=None)
@given(scenes_and_fields(max_radius=10, max_height=9))
def test_accumulation_equals_flood_fill_for_every_engine(case):
    """Every variant (free/directed, stencil 8/16, both cost rules, narrow margins so that
    bands touch the wall, tall scenes with closed bands), every engine's band."""
    scene, u = case
    for name, b in _bands_of_every_engine(scene, u):
        want = band_omega2_flood(scene, b.sites)
        np.testing.assert_array_equal(_one_band_omega2(scene, b.sites), want, err_msg=name)
        np.testing.assert_array_equal(band_omega2(scene, b.sites), want, err_msg=name)


def test_accumulation_equals_flood_fill_on_engine_bands_brute_force():
    rng = np.random.default_rng(11)
    kinds = {"open": 0, "closed": 0, "wall": 0}
    for _ in range(120):
        s = _scene(split_radius=int(rng.integers(2, 30)), fill_height=int(rng.integers(1, 40)),
                  disorder=float(rng.choice([0.0, 0.5, 1.0])),
                  paths=str(rng.choice(["free", "directed"])), stencil=int(rng.choice([8, 16])),
                  cost_rule=str(rng.choice(["midpoint", "arrival"])),
                  margin=int(rng.integers(1, 5)))
        u = strength_field(s, rng)
        x = rng.random()
        if x < 0.3:                     # exact ties and zeros
            u = np.round(3 * u / max(u.max(), 1.0))
        elif x < 0.6:                   # no u_max: bands wander, out to the wall
            u = rng.random(s.shape)
        for name, b in _bands_of_every_engine(s, u):
            np.testing.assert_array_equal(_one_band_omega2(s, b.sites),
                                          band_omega2_flood(s, b.sites), err_msg=f"{name} {s}")
            kinds[b.kind] += 1
            kinds["wall"] += b.touched_wall
    # a band forced along the bottom and up the outer wall (the only zero-cost route)
    s = Scene(split_radius=6, fill_height=5, margin=2)
    u = np.ones(s.shape)
    u[s.split_radius:, 0] = 0.0
    u[s.r_max, :] = 0.0
    for name, b in _bands_of_every_engine(s, u):
        assert b.touched_wall, name
        np.testing.assert_array_equal(_one_band_omega2(s, b.sites), band_omega2_flood(s, b.sites))
        kinds["wall"] += 1
    assert min(kinds.values()) > 0, kinds     # open, closed and wall-touching bands all seen


def _random_walk_band(scene, rng):
    """A random self-avoiding walk of the scene's moves from the source to a target.

    Far more convoluted than a minimal band (it doubles back and touches itself),
    so it exercises the pockets that the flood fill closes off.
    """
    n_r, n_h = scene.shape
    tmask = scene.target_mask()
    moves = [tuple(m) for m in scene.moves]
    while True:
        cur = scene.source
        seen, path = {cur}, [cur]
        while True:
            nxt = [(cur[0] + dr, cur[1] + dh) for dr, dh in moves]
            nxt = [p for p in nxt if 0 <= p[0] < n_r and 0 <= p[1] < n_h and p not in seen]
            if not nxt:
                break
            cur = nxt[rng.integers(len(nxt))]
            seen.add(cur)
            path.append(cur)
            if tmask[cur]:
                return np.array(path, dtype=np.int64)


def test_accumulation_equals_flood_fill_on_random_walks():
    from shearzone_graph.observables.geometry import BandGeometry

    rng = np.random.default_rng(3)
    row_rule = 0
    for _ in range(600):
        s = _scene(split_radius=int(rng.integers(2, 9)), fill_height=int(rng.integers(1, 7)),
                  stencil=int(rng.choice([8, 16])), paths=str(rng.choice(["free", "directed"])),
                  margin=int(rng.integers(1, 4)))
        p = _random_walk_band(s, rng)
        np.testing.assert_array_equal(_one_band_omega2(s, p), band_omega2_flood(s, p),
                                      err_msg=f"{s} {p.tolist()}")
        row_rule += BandGeometry(s).omega2_updates(p) is not None
    assert row_rule > 200    # most walks are measured by the row rule, not the fallback


def test_self_touching_band_is_measured_like_the_flood_fill():
    # The band closes a pocket around (2, 2) by touching itself diagonally; the pocket is
    # cut off from the bottom, so the flood leaves it outer, though it lies left of the band.
    #   h=4   .  .  .  .  B  .
    #   h=3   .  .  B  B  B  .      B: band, p: pocket (outer)
    #   h=2   .  B  p  B  .  .
    #   h=1   .  .  B  .  .  .
    #   h=0   .  .  .  B  .  .
    s = Scene(split_radius=3, fill_height=4, margin=2)
    sites = np.array([[3, 0], [2, 1], [1, 2], [2, 3], [3, 2], [3, 3], [4, 3], [4, 4]])
    want = band_omega2_flood(s, sites)
    assert want[2, 2] == 0
    np.testing.assert_array_equal(_one_band_omega2(s, sites), want)


def test_weighted_bands_are_exact_integers():
    """Tied ends share a band: weights w_k summing to band_weight give sum w_k * field_k."""
    s = Scene(split_radius=8, fill_height=6, margin=2, stencil=16)
    rng = np.random.default_rng(0)
    paths = [_random_walk_band(s, rng) for _ in range(3)]
    acc = _accumulated(s, list(zip(paths, [280, 280, 280])))
    (om,), _, _ = acc.blocks("omega")
    (oc,), _, _ = acc.blocks("occurrence")
    want = sum(280 * band_omega2_flood(s, p).astype(np.int64) for p in paths)
    np.testing.assert_array_equal(om, want)
    assert om.dtype == np.int64 and oc.dtype == np.int64
    occ = np.zeros(s.shape, dtype=np.int64)
    for p in paths:
        occ[p[:, 0], p[:, 1]] += 280
    np.testing.assert_array_equal(oc, occ)


def test_band_weights_must_sum_to_band_weight():
    s = Scene(split_radius=4, fill_height=3)
    acc = BlockAccumulator(s, ("omega",), band_weight=6)
    sites = minimal_band(s, strength_field(s, 0)).sites
    acc.add_band(sites, 2)
    acc.add_band(sites, 2)
    with pytest.raises(ValueError, match="sum to 4, not band_weight = 6"):
        acc.close_band()
    with pytest.raises(ValueError, match="weight must be an integer >= 1"):
        acc.add_band(sites, 1.5)
    with pytest.raises(ValueError, match="band_weight must be"):
        BlockAccumulator(s, ("omega",), band_weight=0)


def test_blocks_state_roundtrip_and_old_checkpoints():
    """Blocks double, burn-in is in whole blocks, and state() is plain fields (format 1)."""
    s = Scene(split_radius=10, fill_height=6)
    rng = np.random.default_rng(2)
    acc = BlockAccumulator(s, ("omega", "occurrence"), max_blocks=2)
    ref = []
    for _ in range(11):
        p = minimal_band(s, strength_field(s, rng)).sites
        acc.add_band(p)
        acc.close_band()
        ref.append(band_omega2_flood(s, p).astype(np.int64))
    # 4 blocks of 1 band merge into 2 of 2; 4 of 2 into 2 of 4; 3 bands fill the current block
    assert acc.block_len == 4 and acc.cur_n == 3
    bl, lens, first = acc.blocks("omega", skip_bands=3)
    assert first == 4 and sum(lens) == 11 - 4
    np.testing.assert_array_equal(np.sum(bl, axis=0), np.sum(ref[4:], axis=0))
    meta, arrays = acc.state()
    np.testing.assert_array_equal(arrays["cur_omega"], np.sum(ref[8:], axis=0))
    # a checkpoint written before the row-crossing form: int32 fields, no band_weight
    old = {k: v.astype(np.int32) for k, v in arrays.items()}
    back = BlockAccumulator.from_state({k: v for k, v in meta.items() if k != "band_weight"},
                                       old, scene=s)
    for name in ("omega", "occurrence"):
        b1, l1, f1 = acc.blocks(name, 3)
        b2, l2, f2 = back.blocks(name, 3)
        assert (l1, f1) == (l2, f2)
        for x, y in zip(b1, b2):
            np.testing.assert_array_equal(x, y)
    p = minimal_band(s, strength_field(s, rng)).sites
    for a in (acc, back):
        a.add_band(p)
        a.close_band()
    np.testing.assert_array_equal(acc.blocks("omega")[0][-1], back.blocks("omega")[0][-1])


@pytest.mark.parametrize("paths", ["free", "directed"])
def test_simulation_fields_equal_the_flood_fill_sum(paths):
    """A fixed-seed run: the accumulated integers equal the flood fill of every band it ran,
    so omega, the fits and m are those of the flood-fill accumulation."""
    from shearzone_graph import Simulation
    from shearzone_graph.dynamics import TIE_WEIGHT
    from shearzone_graph.fits import fit_profile_blocks

    s = Scene(split_radius=24, fill_height=20, disorder=0.3, paths=paths, stencil=16)
    sim = Simulation(s, rng=7, max_blocks=4)
    flood = []
    for _ in range(60):
        b = sim.step()
        k = len(b.tied_ends)   # a tied band counts 1/k for each of its tied ends
        flood.append(sum((TIE_WEIGHT // k) * band_omega2_flood(s, b.with_end(t)).astype(np.int64)
                         for t in b.tied_ends))
    bl, lens, first = sim.acc.blocks("omega", 0)
    np.testing.assert_array_equal(np.sum(bl, axis=0), np.sum(flood, axis=0))
    # block by block, so the jackknife errors are those of the flood fill too
    edges = np.cumsum([0] + lens)
    for blk, a, z in zip(bl, edges[:-1], edges[1:]):
        np.testing.assert_array_equal(blk, np.sum(flood[a:z], axis=0))
    res = sim.result()
    fb, fl, _ = sim.acc.blocks("omega", res.burn_in)
    ref_blocks = []
    edges = np.cumsum([res.burn_in] + fl)
    for a, z, L in zip(edges[:-1], edges[1:], fl):
        ref_blocks.append(np.sum(flood[a:z], axis=0)[:, -1] / (2.0 * L * TIE_WEIGHT))
    ref = fit_profile_blocks(np.arange(s.shape[0], dtype=float), np.array(ref_blocks), fl,
                             kind="surface")
    assert (res.surface.position, res.surface.width) == (ref.position, ref.width)


@pytest.mark.parametrize("max_blocks, dense_at", [(1, None), (2, 600), (2, 10**9), (16, 1500)])
def test_blocks_held_as_updates_equal_dense_blocks(max_blocks, dense_at):
    """Blocks kept as their updates (then dense beyond a quarter of the lattice) hold the
    same integers as blocks built from dense per-band fields, through every merge."""
    s = Scene(split_radius=14, fill_height=10, disorder=0.5)
    rng = np.random.default_rng(3)
    fast = BlockAccumulator(s, ("omega", "occurrence"), max_blocks=max_blocks, band_weight=6)
    dense = BlockAccumulator(s, ("omega", "occurrence"), max_blocks=max_blocks, band_weight=6)
    if dense_at is not None:     # sparse blocks merged with sparse and dense ones
        fast._dense_at = dense_at
    for i in range(70):
        b = minimal_band(s, strength_field(s, rng), "scipy")
        fast.add_band(b.sites, 2)
        fast.add_band(b.sites, 4)
        dense.add_field("omega", 6 * band_omega2_flood(s, b.sites).astype(np.int64))
        occ = np.zeros(s.shape, dtype=np.int64)
        occ[b.sites[:, 0], b.sites[:, 1]] = 6
        dense.add_field("occurrence", occ)
        fast.close_band()
        dense.close_band()
        if i in (0, 5, 33, 69):
            for f in ("omega", "occurrence"):
                for skip in (0, 7):
                    a, la, fa = fast.blocks(f, skip)
                    d, ld, fd = dense.blocks(f, skip)
                    assert (la, fa) == (ld, fd)
                    for x, y in zip(a, d):
                        np.testing.assert_array_equal(x, y)
    m1, a1 = fast.state()
    m2, a2 = dense.state()
    assert m1 == m2 and all(np.array_equal(a1[k], a2[k]) for k in a2)


def test_registry_holds_the_default_set_and_a_band_length_series():
    """Each observable is registered once; "lengths" records the sites of each band."""
    from shearzone_graph import Scene, simulate
    from shearzone_graph.observables import DEFAULT_OBSERVE, REGISTRY

    assert DEFAULT_OBSERVE == ("omega", "occurrence", "ends", "costs")
    assert [REGISTRY[n].kind for n in DEFAULT_OBSERVE] == ["field", "field", "series", "series"]
    sc = Scene(split_radius=8, fill_height=5, disorder=0.5)
    plain = simulate(sc, 40, rng=3)
    more = simulate(sc, 40, rng=3, observe=DEFAULT_OBSERVE + ("lengths",))
    assert plain.per_band == {}
    lengths = more.per_band["lengths"]
    assert lengths.shape == (40,) and lengths.dtype == np.int64 and (lengths >= 2).all()
    np.testing.assert_array_equal(more.omega, plain.omega)
    np.testing.assert_array_equal(more.costs, plain.costs)
    assert more.to_dict()["per_band"]["lengths"] == lengths.tolist()


def test_band_length_series_is_each_bands_sites_and_survives_a_checkpoint():
    from shearzone_graph import Scene
    from shearzone_graph.state import BandState
    from shearzone_graph.step import step

    st = BandState.new(Scene(split_radius=8, fill_height=5, disorder=0.5), seed=2,
                       observe=("omega", "lengths"))
    sizes = [len(step(st).sites) for _ in range(10)]
    assert st.series["length"] == sizes
    back = BandState.from_checkpoint(*st.checkpoint())
    assert back.series["length"] == sizes and back.observe == ("omega", "lengths")
