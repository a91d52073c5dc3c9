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
# the hypothesis strategies live in their own module (hypothesis is imported when one is built)
from ._kit_strategies import SceneCase, scenes, scenes_and_fields, strength_fields

if TYPE_CHECKING:  # pragma: no cover
    from ._typing import ArrayLike, SeedLike
    from .engines.base import EngineLike
    from .graph import RadialCutGraph

__all__ = ["check_band", "check_graph_band", "band_difference", "engine_bands", "conformance",
           "ConformanceReport", "brute_force_cost", "random_cases", "kit_cases", "sized_cases",
           "SceneCase", "describe_band", "scenes", "strength_fields", "scenes_and_fields"]

#: The kit's tiers (:func:`kit_cases`): the lattice sizes ``(R_s, H)`` each adds to the random
#: small cases. ``"default"`` holds the default scene's lattice (``shearzone run``'s R_s = 60,
#: H = 30) and one at R_s = 150 (11 000 - 14 000 sites): an engine that fails only on large
#: lattices fails it. A few seconds on the slowest engine (a pure-Python heap).
TIERS = {"quick": (), "default": ((60, 30), (150, 75)),
         "full": ((60, 30), (150, 75), (300, 150), (600, 300))}


#: The rules a band is checked against, as their messages name them: a path of the scene
#: (validity) and the model's one band per field (docs/model.md, rules 1-4).
RULES = {
    "start": "validity: a band starts at the split point",
    "lattice": "validity: a band stays on the lattice",
    "moves": "validity: a band steps by the scene's moves",
    "simple": "validity: a band visits each site once",
    "absorb": "validity: a band ends at the first target it enters (targets absorb)",
    "end-site": "validity: band.end is the band's last site",
    "kind": "validity: a band ending on the axis is closed, on the surface open",
    "cost": "rule 1 (costs summed forward): the band's cost is its re-summed cost",
    "minimum": "rule 1 (costs summed forward): the band's cost is the minimum over targets",
    "end": "rule 2 (the end is the tied target of smallest node number)",
    "predecessor": "rule 3 (each site's predecessor is the tight one with fewest steps, then "
                   "smallest node number)",
    "tied": "rule 4 (tied ends: every target one step from the exit site at the band's cost)",
}


def _sites_text(sites, k: int = 3) -> str:
    pts = [tuple(int(v) for v in row) for row in np.asarray(sites).reshape(-1, 2)]
    if len(pts) <= 2 * k + 1:
        return " -> ".join(map(str, pts))
    return (" -> ".join(map(str, pts[:k])) + f" -> ... ({len(pts) - 2 * k} more) -> "
            + " -> ".join(map(str, pts[-k:])))


def describe_band(band: Band, who: str | None = None) -> str:
    """One line: whose band, its cost (``repr``), its sites (long ones cut) and its tied ends.

    Parameters
    ----------
    band : Band
        The band.
    who : str, optional
        Its name in the line (default: its engine).

    Returns
    -------
    str
        ``NAME's band: cost C, K sites A -> B -> ..., end E, tied ends [...]``.
    """
    ends = [tuple(int(v) for v in t) for t in getattr(band, "tied_ends", ()) or ()]
    return (f"{who or band.engine or 'the engine'}'s band: cost {float(band.cost)!r}, "
            f"{len(np.asarray(band.sites))} sites {_sites_text(band.sites)}, end "
            f"{tuple(band.end)}, tied ends {ends}")


def _rule_message(rule: str, what: str, band: Band, reference: Band | None = None,
                  resummed: float | None = None) -> str:
    """``RULE: WHAT; the band (and the reference band); their costs``: one message."""
    parts = [f"{RULES[rule]}: {what}", describe_band(band)]
    if resummed is not None:
        parts.append(f"re-summed cost {resummed!r}")
    if reference is not None:
        parts.append(describe_band(reference, "the reference"))
    return "; ".join(parts)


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
        None when they agree; else a message naming the rule the band breaks (a
        higher cost: rule 1; another tied end: rule 2; another tied path: rule 3;
        other tied ends: rule 4), the first differing site, and both bands with
        their costs.
    """
    a, b = np.asarray(reference.sites), np.asarray(band.sites)
    n = min(len(a), len(b))
    diff = np.flatnonzero(np.any(a[:n] != b[:n], axis=1))
    if len(diff) or len(a) != len(b):
        i = int(diff[0]) if len(diff) else n
        ra = tuple(int(v) for v in a[i]) if i < len(a) else "(ended)"
        rb = tuple(int(v) for v in b[i]) if i < len(b) else "(ended)"
        prev = tuple(int(v) for v in a[i - 1]) if i > 0 else None
        same = band.cost == reference.cost
        last = i == len(a) - 1 and i == len(b) - 1
        rule = "minimum" if not same else ("end" if last else "predecessor")
        tie = ("equal costs: a tie broken differently" if same else
               f"costs {band.cost!r} vs reference {reference.cost!r}")
        return _rule_message(rule, f"band differs from the reference at step {i} (after "
                                   f"{prev}): reference goes to {ra}, "
                                   f"{band.engine or 'engine'} to {rb}; {tie}",
                             band, reference)
    if tuple(map(tuple, reference.tied_ends)) != tuple(map(tuple, band.tied_ends)):
        return _rule_message("tied", f"same sites, but tied ends {band.tied_ends} vs reference "
                                     f"{reference.tied_ends} (exit site {reference.exit_site})",
                             band, reference)
    if band.cost != reference.cost:
        return _rule_message("cost", f"same sites, but cost {band.cost!r} vs reference "
                                     f"{reference.cost!r}", band, reference)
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
        Naming the rule the band breaks (:data:`RULES`), what is wrong, the band
        with its cost and, given, the reference band with its cost.
    """
    u = validate_strength(scene, strength)
    s = np.asarray(band.sites)

    def need(ok, rule: str, what) -> None:
        if not ok:
            text = what() if callable(what) else what
            raise AssertionError(_rule_message(rule, text, band, reference, resummed))

    resummed = None
    if not (s.ndim == 2 and s.shape[1] == 2 and len(s) >= 2):
        raise AssertionError(f"{RULES['start']}: sites must be (k>=2, 2), got {s.shape}; "
                             f"band cost {band.cost!r}")
    need(tuple(s[0]) == scene.source, "start",
         lambda: f"band starts at {tuple(s[0])}, not the source {scene.source}")
    n_r, n_h = scene.shape
    need(np.all((s[:, 0] >= 0) & (s[:, 0] < n_r) & (s[:, 1] >= 0) & (s[:, 1] < n_h)),
         "lattice", f"band leaves the lattice ({n_r} x {n_h} sites)")
    steps = {tuple(m) for m in scene.moves}
    for a, b in zip(s[:-1], s[1:]):
        d = (int(b[0] - a[0]), int(b[1] - a[1]))
        need(d in steps, "moves", lambda d=d, a=a: f"step {d} from {tuple(a)} is not an "
                                                   "allowed move of this scene")
    nodes = scene.node(s[:, 0], s[:, 1])
    need(len(np.unique(nodes)) == len(nodes), "simple", "band visits a site twice")
    tmask = scene.target_mask()
    on_target = tmask[s[:, 0], s[:, 1]]
    need(on_target[-1], "absorb", lambda: f"band ends at {tuple(s[-1])}, which is not a target")
    need(not on_target[:-1].any(), "absorb",
         "band passes through a target before its end (targets absorb)")
    end = (int(s[-1, 0]), int(s[-1, 1]))
    need(tuple(band.end) == end, "end-site", lambda: f"band.end {band.end} is not its last site "
                                                     f"{end}")
    kind = "closed" if end[0] == 0 else "open"
    need(band.kind == kind, "kind", lambda: f"band.kind {band.kind!r} but it ends at {end} "
                                            f"({kind})")
    resummed = float(path_cost(scene, u, s))
    need(np.isfinite(band.cost), "cost", lambda: f"band cost is not finite: {band.cost}")
    need(np.isclose(band.cost, resummed, rtol=rtol, atol=0.0), "cost",
         lambda: f"reported cost {band.cost!r} != cost re-summed along the band {resummed!r}")
    ends = [tuple(int(v) for v in t) for t in band.tied_ends]
    need(end in ends, "tied", lambda: f"band.end {end} is not among its tied ends {ends}")
    ex = np.asarray(s[-2])
    for t in ends:
        need(tmask[t] and tuple(np.subtract(t, ex)) in steps, "tied",
             lambda t=t: f"tied end {t} is not a target one step from the exit site "
                         f"{tuple(ex)}")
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
