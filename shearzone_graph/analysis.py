"""Analysis of a run: burn-in, the ensemble fields, the zone fits, their errors, the result.

:func:`analyse` turns the state of a run (:class:`~shearzone_graph.state.BandState`)
into a :class:`SimulationResult`. Errors come from blocks of bands longer
than the autocorrelation time, through the package's one jackknife
(:func:`~shearzone_graph.stats.block_jackknife`).

The result's scalar fields are declared once, in :data:`RESULT_FIELDS`: the
summary, the result store's columns, the CLI's ``--json`` numbers and the
combination of replicas are generated from it.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from ._version import __version__
from .fits import P_REJECT, ZoneFit, fit_profile_blocks
from .observables.registry import observed
from .options import check_count
from .scene import Scene
from .stats import (ErrorBlocks, Stationarity, block_jackknife, error_blocks, group_blocks,
                    integrated_time, replica_estimate, stationarity)

__all__ = ["SimulationResult", "analyse", "combine_replicas", "ResultField", "RESULT_FIELDS",
           "SUMMARY_FIELDS", "NUMBER_KEYS", "HEADLINE", "seed_record"]


@dataclass(frozen=True)
class ResultField:
    """One scalar of a result's summary, declared once.

    Attributes
    ----------
    name : str
        The summary key, store column and ``--json`` key.
    column : str or None
        SQL type of the store column (None: not stored).
    help : str
    value : callable
        ``value(result)``.
    error : callable or None
        ``error(result)`` for a headline number: it then has an ``<name>_err``
        partner (same column type) and is combined over replicas.
    """

    name: str
    column: str | None
    help: str
    value: Callable = field(repr=False, compare=False)
    error: Callable | None = field(default=None, repr=False, compare=False)

    @property
    def headline(self) -> bool:
        return self.error is not None


def _per_second(r) -> float:
    tot = sum(r.timings.get(k, 0.0) for k in ("solve", "refresh", "observe"))
    return (r.bands / tot) if tot > 0 else float("nan")


RESULT_FIELDS: tuple[ResultField, ...] = (
    ResultField("R_c", "REAL", "surface zone position", lambda r: r.surface.position,
                lambda r: r.surface.position_err),
    ResultField("W", "REAL", "surface zone width", lambda r: r.surface.width,
                lambda r: r.surface.width_err),
    ResultField("surface_status", "TEXT", "surface fit status", lambda r: r.surface.status),
    ResultField("h_top", "REAL", "top of a closed zone on the axis", lambda r: r.axis.position,
                lambda r: r.axis.position_err),
    ResultField("W_c", "REAL", "width of a closed zone on the axis", lambda r: r.axis.width,
                lambda r: r.axis.width_err),
    ResultField("axis_status", "TEXT", "axis fit status", lambda r: r.axis.status),
    ResultField("m", "REAL", "order parameter omega(0, H), the fraction of open bands",
                lambda r: r.m, lambda r: r.m_err),
    ResultField("bands", "INTEGER", "bands run in all", lambda r: r.bands),
    ResultField("burn_in", "INTEGER", "bands discarded as transient", lambda r: r.burn_in),
    ResultField("stationary", "INTEGER", "whether the retained series are stationary",
                lambda r: r.stationary),
    ResultField("tau_int_cost", "REAL", "integrated autocorrelation time of the band cost",
                lambda r: r.tau_int.get("cost")),
    ResultField("tau_int_open", "REAL", "integrated autocorrelation time of open/closed",
                lambda r: r.tau_int.get("open")),
    ResultField("n_blocks", "INTEGER", "blocks behind the error bars", lambda r: r.n_blocks),
    ResultField("error_too_short", None, "whether the run is too short to bound its own error",
                lambda r: r.error_too_short),
    ResultField("wall_fraction", None, "fraction of retained bands touching the outer wall",
                lambda r: r.wall_fraction),
    ResultField("bands_per_second", "REAL", "bands per second of band steps", _per_second),
)
#: ``(name, column type)`` of every summary value, errors beside their numbers.
SUMMARY_FIELDS: tuple[tuple[str, str | None], ...] = tuple(
    item for f in RESULT_FIELDS
    for item in ((f.name, f.column),) + (((f"{f.name}_err", f.column),) if f.headline else ()))
#: The headline numbers (combined over replicas).
HEADLINE: tuple[str, ...] = tuple(f.name for f in RESULT_FIELDS if f.headline)
#: The headline numbers with their errors, as ``--json`` writes them.
NUMBER_KEYS: tuple[str, ...] = tuple(k for h in HEADLINE for k in (h, f"{h}_err"))


def seed_record(ss: np.random.SeedSequence) -> dict:
    """``{"entropy", "spawn_key"}`` of a SeedSequence, as plain JSON values."""
    return {"entropy": int(ss.entropy) if not isinstance(ss.entropy, (list, tuple))
            else [int(e) for e in ss.entropy], "spawn_key": [int(k) for k in ss.spawn_key]}


def _versions() -> dict:
    import scipy

    return {"shearzone_graph": __version__, "numpy": np.__version__,
            "scipy": scipy.__version__, "python": sys.version.split()[0]}


@dataclass(frozen=True)
class SimulationResult:
    """What a run measured, with the record needed to reproduce it.

    Parameters
    ----------
    scene : Scene
        The scene that ran.
    engine : str
        Name of the engine (all of them, joined, if a resumed run changed engine).
    seed : dict
        ``{"entropy", "spawn_key"}`` of the run's SeedSequence.
    version : str
        The package version.
    bands, burn_in : int
        Bands run in all, and bands discarded as transient (whole blocks).
    omega : ndarray ``[r, h]`` or None
        Angular velocity / Omega averaged over the bands after the burn-in.
    occurrence : ndarray ``[r, h]`` or None
        Fraction of retained bands through each site (the paper's P(r, h)).
    surface, axis : ZoneFit
        The erf fits of ``omega(r, H)`` (position R_c, width W) and
        ``omega(0, h)`` (position h_top, width W_c).
    m, m_err : float
        Order parameter ``omega(0, H)`` (fraction of open bands) and its error.
    costs, ends_r, ends_h, kinds_open, mean_xi : ndarray or None
        Per-band series (all bands, burn-in included).
    stationary : bool
        Whether every burn-in verdict found a steady state.
    stationarity : dict
        Burn-in verdicts per series (``mean_xi``, ``cost``).
    tau_int, n_eff : dict
        Integrated autocorrelation times and effective sample sizes of the
        per-band series after the burn-in.
    n_blocks, block_len : int
        The blocks behind the error bars, and bands per block: at least
        ``stats.BLOCK_TAUS`` times ``error_tau`` where the run allows
        (:func:`~shearzone_graph.stats.error_blocks`).
    timings : dict
        Seconds spent solving, refreshing, and measuring.
    deterministic : bool
        True for ``disorder = 1``, where one band is the whole answer.
    wall_fraction : float
        Fraction of retained bands that touched the lattice's outer radius.
    notes : list of str
        What the analysis or the run wants the reader to know (withheld fits,
        a resumed checkpoint, a steady state not established).
    bands_used : int
        Bands that enter omega, P, m and the fits (after the burn-in).
    versions : dict
        Versions of this package, numpy (whose generator streams the run
        depends on), scipy and Python.
    engines : dict
        Bands computed by each engine (more than one when a checkpoint was
        resumed on another engine); ``engine`` names them all.
    error_too_short : bool
        The run is too short to bound its own error: fewer than
        ``stats.MIN_BLOCKS`` blocks of ``stats.BLOCK_TAUS`` times ``error_tau``
        fit into it, so its error bars may be too small (a note says how many
        bands would do). Replicas (:func:`run_replicas`) do not depend on it.
    error_tau : float
        ``tau_int`` of the slowest of ``stats.SLOW_SERIES``, which sets the
        block length.
    bands_needed : int
        Bands that would bound the error (0 when the run does).
    options : dict
        The run's options (:class:`~shearzone_graph.options.RunOptions`: bands, engine,
        observe, ties, max_blocks), so that a run with ``ties="outer"`` says so.
    per_band : dict of str to ndarray
        Per-band series of the observed observables that have no field of their own
        (e.g. ``lengths``, the sites of each band, with ``observe`` including
        ``"lengths"``; all bands, burn-in included).
    engine_identities : dict
        ``{name: {"name", "distribution", "version", "package_version"}}`` of the engines
        in ``engines`` (:class:`~shearzone_graph.engines.EngineIdentity`): the distribution
        each came from and its version, so a result says which release computed it.
    """

    scene: Scene
    engine: str
    seed: dict
    version: str
    bands: int
    burn_in: int
    omega: np.ndarray | None
    occurrence: np.ndarray | None
    surface: ZoneFit
    axis: ZoneFit
    m: float
    m_err: float
    costs: np.ndarray | None
    ends_r: np.ndarray | None
    ends_h: np.ndarray | None
    kinds_open: np.ndarray | None
    mean_xi: np.ndarray | None
    stationary: bool
    stationarity: dict
    tau_int: dict
    n_eff: dict
    n_blocks: int
    block_len: int
    timings: dict
    deterministic: bool = False
    wall_fraction: float = float("nan")
    notes: list = field(default_factory=list)
    bands_used: int = 0
    versions: dict = field(default_factory=dict)
    engines: dict = field(default_factory=dict)
    error_too_short: bool = False
    error_tau: float = float("nan")
    bands_needed: int = 0
    options: dict = field(default_factory=dict)
    per_band: dict = field(default_factory=dict)
    engine_identities: dict = field(default_factory=dict)

    @property
    def retained(self) -> int:
        """Bands after the burn-in (all of them enter the averages: ``bands_used``)."""
        return self.bands - self.burn_in

    def surface_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """The surface profile ``(r, omega(r, H))``.

        Returns
        -------
        tuple of ndarray
            ``r`` and ``omega(r, H)``.
        """
        return np.arange(self.scene.shape[0]), self.omega[:, -1]

    def axis_profile(self) -> tuple[np.ndarray, np.ndarray]:
        """The axis profile ``(h, omega(0, h))``.

        Returns
        -------
        tuple of ndarray
            ``h`` and ``omega(0, h)``.
        """
        return np.arange(self.scene.shape[1]), self.omega[0, :]

    def summary(self) -> dict:
        """Collect the scalars in lattice units, under the CLI's names.

        Returns
        -------
        dict
            :data:`SUMMARY_FIELDS`, in order.
        """
        out = {}
        for f in RESULT_FIELDS:
            out[f.name] = f.value(self)
            if f.error is not None:
                out[f"{f.name}_err"] = f.error(self)
        return out

    def to_dict(self) -> dict:
        """Everything, JSON-ready.

        Returns
        -------
        dict
            Every field, arrays as lists and fits as dicts.
        """
        def conv(v):
            if isinstance(v, np.ndarray):
                return v.tolist()
            if isinstance(v, (np.floating, np.integer)):
                return v.item()
            if isinstance(v, ZoneFit):
                return v.to_dict()
            if isinstance(v, Scene):
                return v.to_dict()
            if isinstance(v, dict):
                return {k: conv(x) for k, x in v.items()}
            if isinstance(v, (list, tuple)):
                return [conv(x) for x in v]
            return v
        d = {k: conv(getattr(self, k)) for k in self.__dataclass_fields__}
        d["summary"] = conv(self.summary())
        return d



def _weighted_mean(values, weights) -> float:
    """``sum(w v) / sum(w)``, the sum correctly rounded (the same on every CPU: a BLAS ``ddot``
    sums in the order of the kernel the CPU selects; docs/reproducibility.md)."""
    w = np.asarray(weights, dtype=float)
    return math.fsum((w * np.asarray(values, dtype=float)).tolist()) / math.fsum(w.tolist())


def fit_note(where: str, fit: ZoneFit) -> str | None:
    """The run's note on a fit, or ``None`` when there is nothing to say.

    A withheld number says why (``surface fit [at_boundary]: fitted R_c = ... lies outside
    the lattice ...``). A fit its own chi^2 rejects says two things apart, so that neither is
    read for the other: the fit converged (with its status), and the chi^2 test says the erf
    does not describe the profile within its errors.

    Parameters
    ----------
    where : str
        ``"surface"`` or ``"axis"``.
    fit : ZoneFit
        The fit.

    Returns
    -------
    str or None
        One line for ``SimulationResult.notes``.

    Examples
    --------
    >>> f = ZoneFit(50.0, 5.0, 0.1, 0.1, "ok", chi2=47.5, dof=21, p=0.0008)
    >>> print(fit_note("surface", f))
    surface fit converged (status ok); chi2 test: the erf does not describe the profile within its errors (chi2/dof = 47.5/21 = 2.26, p = 0.0008 < 0.05); its errors are the block jackknife's, not widened
    """
    if fit.reason:
        return f"{where} fit [{fit.status}]: {fit.reason}"
    q = fit.quality
    if not q.rejected:
        return None
    return (f"{where} fit converged (status {fit.status}); chi2 test: the erf does not describe "
            f"the profile within its errors (chi2/dof = {q.chi2:.3g}/{q.dof} = {q.chi2_dof:.2f}, "
            f"p = {q.p:.2g} < {P_REJECT:g}); its errors are the block jackknife's, not widened")


def analyse(state, notes=(), min_burn_in: int = 0) -> SimulationResult:
    """Analyse what has run: burn-in, ensemble fields, fits, errors.

    Parameters
    ----------
    state : BandState
        The run.
    notes : sequence of str
        Messages to add to the result's notes (e.g. about a resumed checkpoint).
    min_burn_in : int
        Discard at least this many bands (the burn-in is the larger of it and the
        MSER verdicts; rounded up to a block boundary as usual). Used to test
        whether discarding more of a run changes the numbers
        (``validation/stationarity.py``). An integer >= 0 (the package's one integer
        rule, :func:`~shearzone_graph.options.check_count`) that leaves at least one band.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ValueError
        No band has run yet, or ``min_burn_in`` is not an integer >= 0, or it leaves no
        band of the run (a one-line message naming it and its value).
    """
    sc = state.scene
    if state.n == 0:
        raise ValueError("no bands have run yet")
    min_burn_in = check_count("min_burn_in", min_burn_in, 0)
    bl = state.acc.block_len if state.acc.fields else 1
    if -(-min_burn_in // bl) * bl >= state.n:
        raise ValueError(
            f"min_burn_in = {min_burn_in} leaves none of the {state.n} band"
            f"{'' if state.n == 1 else 's'} run" + (f" (a burn-in is whole blocks of {bl} "
                                                     "bands)" if bl > 1 else "")
            + f"; give at most {(state.n - 1) // bl * bl}")
    costs = np.array(state.series["cost"])
    mean_xi = np.array(state.series["mean_xi"])
    end_r = np.array(state.series["end_r"], dtype=np.int64)
    # tied ends share the band: its open share, not only its canonical end's kind
    is_open = np.array(state.series.get("open_share") or (end_r > 0), dtype=float)
    notes = list(notes)
    if state.deterministic:
        verdicts = {"mean_xi": Stationarity(0, True, 0.0, 1.0, "deterministic (alpha = 1)"),
                    "cost": Stationarity(0, True, 0.0, 1.0, "deterministic (alpha = 1)")}
        notes.append("alpha = 1 is deterministic: a single band is the whole answer")
    else:
        verdicts = {"mean_xi": stationarity(mean_xi, upward_only=True),
                    "cost": stationarity(costs)}
    stationary = all(v.stationary for v in verdicts.values())
    want = max(max(v.burn_in for v in verdicts.values()), int(min_burn_in))
    if not stationary:
        notes.append("not stationary: " + "; ".join(
            f"{k}: {v.reason}" for k, v in verdicts.items() if not v.stationary))
    tau, neff = {}, {}
    omega = occurrence = None
    surface = axis = ZoneFit(np.nan, np.nan, np.nan, np.nan, "not_measured")
    m = m_err = np.nan
    n_blocks = 0
    burn_in = want
    bands_used = state.n - want
    block_len = state.acc.block_len
    plan = ErrorBlocks(1, block_len, 0, float("nan"), "", False, 0)
    if state.acc.fields:
        ob, lens, burn_in = _blocks(state, state.acc.fields[0], want)
        tau, neff = _times(state, burn_in, costs, is_open, end_r, mean_xi)
        plan = error_blocks(lens, tau, burn_in, deterministic=state.deterministic)
        block_len = plan.block_len
    if "omega" in state.acc.fields:
        ob, lens, burn_in = _blocks(state, "omega", want)
        ob, lens = group_blocks(ob, lens, plan.group)
        n_blocks = len(ob)
        nb = float(sum(lens))
        total = np.sum(ob, axis=0, dtype=np.int64)
        bw = float(state.acc.band_weight)
        omega = total / (2.0 * nb * bw)
        surf_blocks = np.array([b[:, -1] / (2.0 * L * bw) for b, L in zip(ob, lens)])
        axis_blocks = np.array([b[0, :] / (2.0 * L * bw) for b, L in zip(ob, lens)])
        r = np.arange(sc.shape[0], dtype=float)
        h = np.arange(sc.shape[1], dtype=float)
        surface = fit_profile_blocks(r, surf_blocks, lens, kind="surface")
        axis = fit_profile_blocks(h, axis_blocks, lens, kind="axis")
        m = float(omega[0, -1])
        w = np.asarray(lens, dtype=float)
        # the length-weighted mean of omega(0, H) over blocks
        _, m_err = block_jackknife(surf_blocks[:, 0], _weighted_mean,
                                   weights=w)
        m_err = float(m_err)
        bands_used = int(w.sum())
        if state.deterministic:
            m_err = 0.0
            surface = _exact_errors(surface)
            axis = _exact_errors(axis)
        notes += [n for n in (fit_note("surface", surface), fit_note("axis", axis)) if n]
    if "occurrence" in state.acc.fields:
        obk, lens, burn_in = _blocks(state, "occurrence", want)
        obk, lens = group_blocks(obk, lens, plan.group)
        n_blocks = len(obk)
        bands_used = int(sum(lens))
        occurrence = (np.sum(obk, axis=0, dtype=np.int64)
                      / (float(sum(lens)) * state.acc.band_weight))
    if not tau:
        tau, neff = _times(state, burn_in, costs, is_open, end_r, mean_xi)
    if plan.too_short:
        notes.append(plan.note)
    # what the observed series put in the result: its own fields, or per_band
    exposed = {"costs": None, "ends_r": None, "ends_h": None, "kinds_open": None}
    per_band = {}
    for obs in observed(state.observe):
        for k, v in obs.result(state.series).items():
            (exposed if k in exposed else per_band)[k] = v
    wall = np.asarray(state.series.get("wall", []), dtype=float)[burn_in:]
    wall_fraction = float(wall.mean()) if wall.size else float("nan")
    if wall_fraction > 0.01:
        notes.append(f"{100 * wall_fraction:.1f}% of bands touched the outer wall "
                     f"r = {sc.r_max}: widen the margin")
    return SimulationResult(
        scene=sc, engine=state.engine_label, seed=seed_record(state.seedseq),
        version=__version__, bands=state.n, burn_in=int(burn_in), omega=omega,
        occurrence=occurrence, surface=surface, axis=axis, m=m, m_err=m_err,
        **exposed, mean_xi=mean_xi, stationary=stationary,
        stationarity={k: asdict(v) for k, v in verdicts.items()}, tau_int=tau, n_eff=neff,
        n_blocks=n_blocks, block_len=block_len, timings=dict(state.timings),
        deterministic=state.deterministic, wall_fraction=wall_fraction,
        notes=notes,
        bands_used=bands_used, versions=_versions(), engines=dict(state.engine_bands),
        error_too_short=plan.too_short, error_tau=plan.tau, bands_needed=plan.bands_needed,
        options=state.options().to_dict(), per_band=per_band,
        engine_identities=state.engine_identities())



def _times(state, burn_in, costs, is_open, end_r, mean_xi) -> tuple[dict, dict]:
    """``tau_int`` and ``n_eff`` of the per-band series after the burn-in."""
    tau, neff = {}, {}
    keep = slice(burn_in, None)
    for k, series in (("cost", costs), ("open", is_open), ("end_r", end_r.astype(float)),
                      ("mean_xi", mean_xi)):
        t = integrated_time(series[keep]) if not state.deterministic else 1.0
        tau[k] = t
        neff[k] = (len(series[keep]) / t) if np.isfinite(t) else float("nan")
    return tau, neff


def _blocks(state, name, want):
    """Blocks after the burn-in; with too few bands for blocks, everything run so far."""
    tiny = state.deterministic or state.n < 2 * state.acc.block_len
    return state.acc.blocks(name, 0 if tiny else want)



def _exact_errors(f: ZoneFit) -> ZoneFit:
    return ZoneFit(f.position, f.width, 0.0 if np.isfinite(f.position) else np.nan,
                   0.0 if np.isfinite(f.width) else np.nan, f.status, f.reason, f.chi2, f.dof,
                   f.p)



def combine_replicas(results) -> dict:
    """Mean and standard error over replicas of each headline number (NaNs skipped).

    Parameters
    ----------
    results : sequence of SimulationResult

    Returns
    -------
    dict
        ``replicas``, and for each headline number ``X`` (:data:`HEADLINE`):
        ``X`` (mean), ``X_err`` (standard error of the mean) and ``X_n``
        (replicas with a finite value).

    Notes
    -----
    The error is the replicas' spread (:func:`stats.replica_estimate`), the
    calibrated error bar of the package (docs/accuracy.md).
    """
    out = {"replicas": len(results)}
    for k in HEADLINE:
        out[k], out[f"{k}_err"], out[f"{k}_n"] = replica_estimate(
            [r.summary()[k] for r in results])
    return out
