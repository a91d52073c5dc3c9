"""Conformance kit: validate any band engine against the reference.

Use it to prove that your own engine agrees with the ``scipy`` oracle:

>>> from shearzone_graph import Scene, strength_field, minimal_band
>>> from shearzone_graph.testing import check_band, conformance, random_cases
>>> cases = random_cases(n=5, rng=0)
>>> report = conformance(lambda s, u: minimal_band(s, u, "networkx"), cases)
>>> report.ok, report.n_cases
(True, 5)

What is checked:

* :func:`check_band` validates a band *by its own merits*: it starts at the
  split point, uses only the scene's moves, stays on the lattice, visits no
  site twice, ends at the first target it enters, has the right kind, and its
  reported cost equals the cost re-summed along its sites. Given the
  reference band too, it checks that the band *is* the reference band: the
  model defines one band per field (docs/model.md), so sites, tied ends and
  cost must all agree; :func:`band_difference` says where they part.
* :func:`conformance` runs an engine callable on many ``(scene, strength)``
  cases (by default the kit's ``"default"`` tier, :func:`kit_cases`: small random
  cases of every variant *and* the lattices engines run at, the default scene's
  R_s = 60, H = 30 and R_s = 150), checks every band against the reference's, and
  reports the worst relative cost disagreement and every band that differs.
* :func:`engine_bands` runs every registered engine that can serve a scene
  (the compiled ones included) and checks each against the oracle.
* :func:`brute_force_cost` enumerates every simple path on tiny lattices: an
  oracle independent of Dijkstra.
* hypothesis strategies :func:`scenes`, :func:`strength_fields` and
  :func:`scenes_and_fields` generate inputs, including zero strengths and
  exact ties.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Callable, Iterable

import numpy as np

from ._signals import interrupt_behind
from .band import Band, path_cost
from .engines import engines_for, get_engine, minimal_band
from .scene import COST_RULES, PATHS, SCENE_FIELDS, STENCILS, Scene
from .strength import as_rng, strength_field, validate_strength

if TYPE_CHECKING:  # pragma: no cover
    from hypothesis.strategies import SearchStrategy

    from ._typing import ArrayLike, SeedLike
    from .engines.base import EngineLike
    from .graph import RadialCutGraph

__all__ = ["check_band", "check_graph_band", "band_difference", "engine_bands", "conformance",
           "ConformanceReport", "brute_force_cost", "random_cases", "kit_cases", "sized_cases",
           "scenes", "strength_fields", "scenes_and_fields"]

#: The kit's tiers (:func:`kit_cases`): the lattice sizes ``(R_s, H)`` each adds to the random
#: small cases. ``"default"`` holds the default scene's lattice (``shearzone run``'s R_s = 60,
#: H = 30) and one at R_s = 150 (11 000 - 14 000 sites): an engine that fails only on large
#: lattices fails it. A few seconds on the slowest engine (a pure-Python heap).
TIERS = {"quick": (), "default": ((60, 30), (150, 75)),
         "full": ((60, 30), (150, 75), (300, 150), (600, 300))}


def band_difference(reference: Band, band: Band) -> str | None:
    """``None`` if ``band`` is ``reference`` (sites, tied ends, cost), else where they part.

    Parameters
    ----------
    reference : Band
        The oracle's band of the field.
    band : Band
        The band to compare with it.

    Returns
    -------
    str or None
        None when they agree; else a sentence naming the first differing site
        and whether the two paths cost the same (a tie broken another way) or not.
    """
    a, b = np.asarray(reference.sites), np.asarray(band.sites)
    n = min(len(a), len(b))
    diff = np.flatnonzero(np.any(a[:n] != b[:n], axis=1))
    if len(diff) or len(a) != len(b):
        i = int(diff[0]) if len(diff) else n
        ra = tuple(int(v) for v in a[i]) if i < len(a) else "(ended)"
        rb = tuple(int(v) for v in b[i]) if i < len(b) else "(ended)"
        prev = tuple(int(v) for v in a[i - 1]) if i > 0 else None
        tie = ("equal costs: a tie broken differently" if band.cost == reference.cost else
               f"costs {band.cost!r} vs reference {reference.cost!r}")
        return (f"band differs from the reference at step {i} (after {prev}): reference goes to "
                f"{ra}, {band.engine or 'engine'} to {rb}; {tie}")
    if tuple(map(tuple, reference.tied_ends)) != tuple(map(tuple, band.tied_ends)):
        return (f"same sites, but tied ends {band.tied_ends} vs reference {reference.tied_ends} "
                f"(exit site {reference.exit_site})")
    if band.cost != reference.cost:
        return f"same sites, but cost {band.cost!r} vs reference {reference.cost!r}"
    return None


def check_band(scene: Scene, strength: ArrayLike, band: Band, rtol: float = 1e-12,
               reference: Band | None = None) -> None:
    """Raise ``AssertionError`` unless ``band`` is a valid band of ``scene`` with its stated cost.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    strength : array_like, shape ``scene.shape``
        Site strengths ``u[r, h]``.
    band : Band
        The band to check: allowed moves, no repeated site, ends on its first
        target, kind and tied ends consistent, cost re-summed within ``rtol``.
    rtol : float
        Relative tolerance of the re-summed cost.
    reference : Band, optional
        The oracle's band of the same field; then ``band`` must also be that
        band: same sites, same tied ends, same cost bit for bit.

    Raises
    ------
    AssertionError
        Naming the first property that fails.
    """
    u = validate_strength(scene, strength)
    s = np.asarray(band.sites)
    assert s.ndim == 2 and s.shape[1] == 2 and len(s) >= 2, f"sites must be (k>=2, 2), got {s.shape}"
    assert tuple(s[0]) == scene.source, f"band starts at {tuple(s[0])}, not the source {scene.source}"
    n_r, n_h = scene.shape
    assert np.all((s[:, 0] >= 0) & (s[:, 0] < n_r) & (s[:, 1] >= 0) & (s[:, 1] < n_h)), \
        "band leaves the lattice"
    steps = {tuple(m) for m in scene.moves}
    for a, b in zip(s[:-1], s[1:]):
        d = (int(b[0] - a[0]), int(b[1] - a[1]))
        assert d in steps, f"step {d} from {tuple(a)} is not an allowed move of this scene"
    nodes = scene.node(s[:, 0], s[:, 1])
    assert len(np.unique(nodes)) == len(nodes), "band visits a site twice"
    tmask = scene.target_mask()
    on_target = tmask[s[:, 0], s[:, 1]]
    assert on_target[-1], f"band ends at {tuple(s[-1])}, which is not a target"
    assert not on_target[:-1].any(), "band passes through a target before its end (targets absorb)"
    end = (int(s[-1, 0]), int(s[-1, 1]))
    assert tuple(band.end) == end, f"band.end {band.end} is not its last site {end}"
    kind = "closed" if end[0] == 0 else "open"
    assert band.kind == kind, f"band.kind {band.kind!r} but it ends at {end} ({kind})"
    recomputed = path_cost(scene, u, s)
    assert np.isfinite(band.cost), f"band cost is not finite: {band.cost}"
    assert np.isclose(band.cost, recomputed, rtol=rtol, atol=0.0), \
        f"reported cost {band.cost!r} != cost re-summed along the band {recomputed!r}"
    ends = [tuple(int(v) for v in t) for t in band.tied_ends]
    assert end in ends, f"band.end {end} is not among its tied ends {ends}"
    ex = np.asarray(s[-2])
    for t in ends:
        assert tmask[t] and tuple(np.subtract(t, ex)) in steps, \
            f"tied end {t} is not a target one step from the exit site {tuple(ex)}"
    if reference is not None:
        why = band_difference(reference, band)
        assert why is None, why


def check_graph_band(graph: RadialCutGraph, band: Band) -> None:
    """Raise ``AssertionError`` unless ``band`` is the oracle's band of ``graph``'s current field.

    :func:`check_band` with the reference solved by scipy on the same graph: a
    valid band, with the oracle's sites, tied ends and cost bit for bit. For
    engines checked in the loop, after in-place refreshes of the graph.

    Parameters
    ----------
    graph : RadialCutGraph
        The graph the band was solved on (its scene and current strengths).
    band : Band
        The engine's band.

    Raises
    ------
    AssertionError
        Naming the first property or step that differs.
    """
    from .engines.scipy_engine import ScipyEngine

    check_band(graph.scene, graph.strength, band, reference=ScipyEngine().solve(graph))


def engine_bands(scene: Scene, strength: ArrayLike, rtol: float = 1e-12) -> dict[str, Band]:
    """The band on every registered engine that serves ``scene``, each checked against the oracle.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    strength : array_like, shape ``scene.shape``
        Site strengths ``u[r, h]``.
    rtol : float
        Relative tolerance of each band's re-summed cost.

    Returns
    -------
    dict
        ``{engine name: Band}``.

    Raises
    ------
    AssertionError
        Naming the engine and the first difference if any engine's band is not
        the oracle's.
    """
    u = validate_strength(scene, strength)
    ref = minimal_band(scene, u, "scipy")
    check_band(scene, u, ref, rtol=rtol)
    out = {}
    for name in engines_for(scene):
        b = ref if name == "scipy" else minimal_band(scene, u, name)
        try:
            check_band(scene, u, b, rtol=rtol, reference=ref)
        except AssertionError as exc:
            raise AssertionError(f"engine {name!r}: {exc}") from None
        out[name] = b
    return out


@dataclass
class ConformanceReport:
    """Outcome of :func:`conformance`.

    Parameters
    ----------
    n_cases : int
        Cases run.
    worst_rel : float
        The largest ``|cost - reference| / max(|reference|, tiny)`` found.
    worst_case : int or None
        Its index in the cases.
    failures : list of (int, str)
        ``(index, message)`` for bands that failed :func:`check_band`, exceeded
        ``rtol`` or differ from the reference band.
    """

    n_cases: int = 0
    worst_rel: float = 0.0
    worst_case: int | None = None
    failures: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when no case failed."""
        return not self.failures


def _as_callable(engine) -> Callable[[Scene, np.ndarray], Band]:
    if callable(engine) and not isinstance(engine, str) and not hasattr(engine, "solve"):
        return engine
    eng = get_engine(engine)
    return lambda s, u: minimal_band(s, u, eng)


def conformance(engine: EngineLike | Callable[[Scene, np.ndarray], Band],
                cases: Iterable | None = None,
                reference: EngineLike | Callable[[Scene, np.ndarray], Band] = "scipy",
                rtol: float = 1e-12) -> ConformanceReport:
    """Run ``engine`` on ``(scene, strength)`` cases against ``reference``.

    Parameters
    ----------
    engine : str, Engine or callable ``(scene, strength) -> Band``
        The engine under test.
    cases : iterable of ``(Scene, ndarray)``, optional
        Scenes and strength fields (:func:`random_cases`, a corpus). Default: the
        kit's ``"default"`` tier (:func:`kit_cases`), which reaches the sizes
        engines run at.
    reference : str, Engine or callable
        The oracle (default: scipy Dijkstra).
    rtol : float
        Relative cost tolerance.

    Returns
    -------
    ConformanceReport
        Each case passes when the band is valid, its cost within ``rtol`` and
        its sites those of the reference band.
    """
    run, ref = _as_callable(engine), _as_callable(reference)
    if cases is None:
        cases = kit_cases("default")
    rep = ConformanceReport()
    for i, (scene, u) in enumerate(cases):
        rep.n_cases += 1
        ref_band = ref(scene, u)
        want = ref_band.cost
        try:
            band = run(scene, u)
        except Exception as exc:  # noqa: BLE001 - an engine that crashes fails this case
            interrupt = interrupt_behind(exc)
            if interrupt is not None:   # an interrupt, disguised: not a crash
                raise interrupt from None
            rep.failures.append((i, f"engine raised {type(exc).__name__}: {exc} (on "
                                    f"{scene.describe()}; {scene.n_sites} sites)"))
            continue
        try:
            check_band(scene, u, band, rtol=rtol)
        except AssertionError as exc:
            rep.failures.append((i, f"invalid band: {exc}"))
            continue
        rel = abs(band.cost - want) / max(abs(want), np.finfo(float).tiny)
        if rel > rep.worst_rel or rep.worst_case is None:
            rep.worst_rel, rep.worst_case = max(rel, rep.worst_rel), i
        if rel > rtol:
            rep.failures.append((i, f"cost {band.cost!r} vs reference {want!r} (rel {rel:.3g})"))
        elif (why := band_difference(ref_band, band)) is not None:
            rep.failures.append((i, why))
    return rep


def random_cases(n: int = 50, rng: SeedLike = None, max_radius: int = 12, max_height: int = 10,
                 paths: str | None = None, **fixed) -> list[tuple[Scene, np.ndarray]]:
    """``n`` random ``(scene, strength)`` cases (all variants unless fixed).

    Parameters
    ----------
    n : int
        Number of cases.
    rng : int, SeedSequence, Generator or None
        Seed of the draws.
    max_radius, max_height : int
        Largest ``split_radius`` and ``fill_height`` drawn.
    paths : {"free", "directed"}, optional
        Fix the paths (default: drawn).
    **fixed
        Further scene fields to fix. The free lattice's own (``margin``,
        ``outer_radius``) apply to the cases with free paths.

    Returns
    -------
    list of (Scene, ndarray)
        Scenes with a drawn strength field each.
    """
    free_only = {f.name for f in SCENE_FIELDS if f.free_only}
    rng = as_rng(rng)
    out = []
    for _ in range(n):
        kw = dict(split_radius=int(rng.integers(1, max_radius + 1)),
                  fill_height=int(rng.integers(1, max_height + 1)),
                  disorder=float(rng.choice([0.0, 0.43, 0.5, 1.0, rng.random()])),
                  stencil=int(rng.choice(STENCILS)),
                  paths=paths or str(rng.choice(PATHS)),
                  cost_rule=str(rng.choice(COST_RULES)))
        kw.update(fixed)
        if kw["paths"] == "directed":
            kw = {k: v for k, v in kw.items() if k not in free_only}
        s = Scene(**kw)
        out.append((s, strength_field(s, rng)))
    return out


def sized_cases(sizes: Iterable[tuple[int, int]], rng: SeedLike = 0, disorder: float = 0.5) -> list[tuple[Scene, np.ndarray]]:
    """A drawn field on lattices of each size: both paths, and at the smallest size every variant.

    Parameters
    ----------
    sizes : iterable of (int, int)
        ``(split_radius, fill_height)`` pairs.
    rng : int, SeedSequence, Generator or None
        Seed of the fields.
    disorder : float
        The disorder alpha of every scene.

    Returns
    -------
    list of (Scene, ndarray)
        Every variant (paths, cost rule, stencil) at the first size, the default
        variant on free and directed paths at the others.
    """
    rng = as_rng(rng)
    out = []
    for i, (R_s, H) in enumerate(sizes):
        variants = ([dict(paths=p, cost_rule=c, stencil=st) for p in PATHS for c in COST_RULES
                     for st in STENCILS] if i == 0 else [dict(paths=p) for p in PATHS])
        for v in variants:
            s = Scene(split_radius=int(R_s), fill_height=int(H), disorder=disorder, **v)
            out.append((s, strength_field(s, rng)))
    return out


def kit_cases(tier: str = "default", rng: SeedLike = 0, n: int = 50) -> list[tuple[Scene, np.ndarray]]:
    """The cases of one tier of the kit: ``n`` small random cases and the tier's sizes.

    Parameters
    ----------
    tier : {"quick", "default", "full"}
        ``"quick"``: small lattices only (up to R_s = 12); ``"default"``: also the
        default scene's lattice (R_s = 60, H = 30; every variant) and R_s = 150;
        ``"full"``: also R_s = 300 and 600 (:data:`TIERS`).
    rng : int, SeedSequence, Generator or None
        Seed of the draws.
    n : int
        Small random cases (:func:`random_cases`).

    Returns
    -------
    list of (Scene, ndarray)
        The random cases first, then the sized ones (:func:`sized_cases`).
    """
    if tier not in TIERS:
        raise ValueError(f"tier must be one of {', '.join(map(repr, TIERS))}; got {tier!r}")
    rng = as_rng(rng)
    return random_cases(n=n, rng=rng) + sized_cases(TIERS[tier], rng)


def brute_force_cost(scene: Scene, strength: ArrayLike) -> float:
    """Minimum cost over *all* simple paths from the source to a target (tiny lattices only).

    Parameters
    ----------
    scene : Scene
        At most 16 sites (simple paths grow factorially).
    strength : array_like, shape ``scene.shape``
        Site strengths ``u[r, h]``.
        Site strengths ``u[r, h]``.

    Returns
    -------
    float
        The exact minimum, by depth-first enumeration.
    """
    u = validate_strength(scene, strength)
    # simple paths grow factorially: a 5 x 4 free 16-stencil lattice took ~1 min
    if scene.n_sites > 16:
        raise ValueError(f"brute force is for lattices of <= 16 sites, got {scene.n_sites}")
    n_r, n_h = scene.shape
    tmask = scene.target_mask()
    moves = [tuple(map(int, m)) for m in scene.moves]
    best = [np.inf]
    rs, _ = scene.source
    seen = np.zeros(scene.shape, dtype=bool)

    # each step's cost once, from the scene's rule (path_cost of the two-site path)
    steps = {}
    for r in range(n_r):
        for h in range(n_h):
            steps[r, h] = [(r + dr, h + dh, path_cost(scene, u, [(r, h), (r + dr, h + dh)]))
                           for dr, dh in moves
                           if 0 <= r + dr < n_r and 0 <= h + dh < n_h]

    def dfs(r, h, cost):
        if tmask[r, h]:
            best[0] = min(best[0], cost)
            return
        seen[r, h] = True
        for r2, h2, c in steps[r, h]:
            if not seen[r2, h2]:
                dfs(r2, h2, cost + c)
        seen[r, h] = False

    dfs(rs, 0, 0.0)
    return best[0]


# --- hypothesis strategies -------------------------------------------------------
def scenes(max_radius: int = 8, max_height: int = 6, **fixed) -> SearchStrategy:
    """Strategy for small valid scenes; keyword arguments fix fields or give strategies.

    Parameters
    ----------
    max_radius, max_height : int
        Largest ``split_radius`` and ``fill_height``.
    **fixed
        Scene fields fixed to a value or drawn from a given strategy.

    Returns
    -------
    hypothesis.strategies.SearchStrategy
        Of :class:`Scene`.
    """
    from hypothesis import strategies as st

    def strat(name, default):
        v = fixed.get(name, default)
        return v if hasattr(v, "example") or hasattr(v, "map") else st.just(v)

    def with_paths(paths: str):
        # a margin shapes the free lattice only (a directed Scene refuses one)
        margin = st.one_of(st.none(), st.integers(1, 4)) if paths == "free" else st.none()
        return st.builds(
            Scene,
            split_radius=strat("split_radius", st.integers(1, max_radius)),
            fill_height=strat("fill_height", st.integers(1, max_height)),
            disorder=strat("disorder", st.one_of(st.sampled_from([0.0, 0.43, 1.0]),
                                                  st.floats(0.0, 1.0))),
            stencil=strat("stencil", st.sampled_from(STENCILS)),
            paths=st.just(paths),
            cost_rule=strat("cost_rule", st.sampled_from(COST_RULES)),
            margin=strat("margin", margin),
        )

    return strat("paths", st.sampled_from(PATHS)).flatmap(with_paths)


def strength_fields(scene: Scene) -> SearchStrategy:
    """Strategy for strength fields of ``scene``: drawn, tie-heavy integers, or arbitrary.

    Built with ``.map`` (never ``.filter``): a seed becomes a drawn field; small
    integers give exact ties and zeros; floats cover wide magnitudes.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.

    Returns
    -------
    hypothesis.strategies.SearchStrategy
        Of float64 arrays of shape ``scene.shape``.
    """
    from hypothesis import strategies as st
    from hypothesis.extra import numpy as hnp

    drawn = st.integers(0, 2**32 - 1).map(lambda seed: strength_field(scene, seed))
    ties = hnp.arrays(np.int64, scene.shape, elements=st.integers(0, 3)).map(
        lambda a: a.astype(np.float64))
    scaled_ties = ties.map(lambda a: a * np.maximum(scene.u_max(), 1.0))
    # zero or normal floats: validate_strength refuses subnormal strengths
    wide = hnp.arrays(np.float64, scene.shape,
                      elements=st.one_of(st.just(0.0), st.floats(2.0 ** -1020, 1e6)))
    return st.one_of(drawn, ties, scaled_ties, wide)


def scenes_and_fields(**kw) -> SearchStrategy:
    """Strategy for ``(scene, strength)`` pairs.

    Parameters
    ----------
    **kw
        Passed to :func:`scenes`.

    Returns
    -------
    hypothesis.strategies.SearchStrategy
        Of ``(Scene, ndarray)``.
    """
    return scenes(**kw).flatmap(lambda s: strength_fields(s).map(lambda u: (s, u)))
