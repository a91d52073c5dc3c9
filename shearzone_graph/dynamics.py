"""Self-organised dynamics: the ensemble of bands that makes the shear zone.

Each step finds the minimal band, records what was asked for, and redraws the
strengths on the band and its neighbourhood (the scene's ``refresh`` rule),
rewriting only the affected arcs of the graph in place. The average over
bands after a burn-in is the angular-velocity field.

Reproducibility: a run is a pure function of (scene, bands, engine, seed).
Randomness comes from one ``numpy.random.Generator`` seeded by a
``SeedSequence``; replicas use ``SeedSequence.spawn`` children. A run can be
checkpointed and resumed; with a stateless engine (``scipy``, ``networkx``,
``dag``) the resumed run equals the uninterrupted one bit for bit.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from ._version import __version__
from .engines import get_engine
from .executor import LocalExecutor
from .fits import ZoneFit, fit_profile_blocks
from .graph import RadialCutGraph
from .persist import read_checkpoint, write_checkpoint
from .observables import OBSERVABLES, BlockAccumulator
from .rules import refresh_rule, strength_rule
from .scene import Scene
from .stats import Stationarity, block_jackknife, integrated_time, replica_estimate, stationarity
from .strength import strength_from_xi

__all__ = ["simulate", "Simulation", "SimulationResult", "refresh_sites", "run_replicas",
           "combine_replicas"]

def refresh_sites(scene: Scene, sites: np.ndarray) -> np.ndarray:
    """Flat node numbers (sorted, unique) whose strengths the scene's refresh rule redraws."""
    return refresh_rule(scene.refresh).sites(scene, sites)


def _versions() -> dict:
    import scipy

    return {"shearzone_graph": __version__, "numpy": np.__version__,
            "scipy": scipy.__version__, "python": sys.version.split()[0]}


def _seed_sequence(rng) -> np.random.SeedSequence:
    if isinstance(rng, np.random.SeedSequence):
        return rng
    if isinstance(rng, np.random.Generator):
        raise ValueError("simulate needs a seed (int or SeedSequence), not a Generator, so that "
                         "the run can be recorded and reproduced")
    if rng is not None and (isinstance(rng, bool) or not isinstance(rng, (int, np.integer))):
        raise ValueError(f"seed must be an integer >= 0 or None, got {rng!r}")
    if rng is not None and rng < 0:
        raise ValueError(f"seed must be an integer >= 0, got {rng!r}")
    return np.random.SeedSequence(rng)


def _seed_record(ss: np.random.SeedSequence) -> dict:
    return {"entropy": int(ss.entropy) if not isinstance(ss.entropy, (list, tuple))
            else [int(e) for e in ss.entropy], "spawn_key": [int(k) for k in ss.spawn_key]}


#: Integer weight of one band in the accumulated fields: divisible by every number of tied
#: ends that can occur (at most 10 targets are one step of the 16-stencil from a site).
TIE_WEIGHT = 2520
#: ``share``: a band with k tied final steps counts 1/k for each (the default, tie-symmetric);
#: ``canonical``: only the band the rule picks (its end: smallest r, then smallest h).
TIE_CONVENTIONS = ("share", "canonical")


def share_tied_ends(acc, band, weight: int = TIE_WEIGHT) -> None:
    """Add ``band`` to ``acc`` with its weight shared equally among its tied ends.

    The tie-symmetric convention of docs/model.md: a band whose final step ties
    between ``k`` targets counts ``1/k`` for each of the ``k`` equally cheap
    bands, so no side of a symmetric tie is preferred in omega, P or m.
    """
    ends = band.tied_ends
    k = len(ends)
    if weight % k:
        raise ValueError(f"band weight {weight} is not divisible by {k} tied ends")
    if k == 1:
        acc.add_band(band.sites, weight)
        return
    for t in ends:
        acc.add_band(band.with_end(t), weight // k)


def open_share(band) -> float:
    """Fraction of the band's tied ends on the surface (1.0 or 0.0 without a tie)."""
    ends = band.tied_ends
    return sum(1 for t in ends if t[0] > 0) / len(ends)


@dataclass(frozen=True)
class SimulationResult:
    """What a run measured, with the record needed to reproduce it.

    Attributes
    ----------
    scene, engine, seed, version
        The inputs: the scene, engine name, ``{"entropy", "spawn_key"}`` of the
        SeedSequence, and the package version.
    bands, burn_in : int
        Bands run in all, and bands discarded as transient (whole blocks).
    omega : ndarray ``[r, h]`` or None
        Angular velocity / Omega averaged over the bands after the burn-in.
    occurrence : ndarray ``[r, h]`` or None
        Fraction of retained bands through each site (the paper's P(r, h)).
    surface, axis : ZoneFit
        erf fits of ``omega(r, H)`` (position R_c, width W) and
        ``omega(0, h)`` (position h_top, width W_c).
    m, m_err : float
        Order parameter ``omega(0, H)`` (fraction of open bands) and its error.
    costs, ends_r, ends_h, kinds_open, mean_xi : ndarray or None
        Per-band series (all bands, burn-in included).
    stationarity : dict
        Burn-in verdicts per series (``mean_xi``, ``cost``).
    tau_int, n_eff : dict
        Integrated autocorrelation times and effective sample sizes of the
        per-band series after the burn-in.
    timings : dict
        Seconds spent solving, refreshing, and measuring.
    wall_fraction : float
        Fraction of retained bands that touched the lattice's outer radius.
    bands_used : int
        Bands that enter omega, P, m and the fits (after the burn-in).
    versions : dict
        Versions of this package, numpy (whose generator streams the run
        depends on), scipy and Python.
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

    @property
    def retained(self) -> int:
        """Bands after the burn-in (all of them enter the averages: ``bands_used``)."""
        return self.bands - self.burn_in

    def surface_profile(self):
        """``(r, omega(r, H))``."""
        return np.arange(self.scene.shape[0]), self.omega[:, -1]

    def axis_profile(self):
        """``(h, omega(0, h))``."""
        return np.arange(self.scene.shape[1]), self.omega[0, :]

    def summary(self) -> dict:
        """Scalars in lattice units, under the CLI's names."""
        s, a = self.surface, self.axis
        tot = sum(self.timings.get(k, 0.0) for k in ("solve", "refresh", "observe"))
        return {
            "R_c": s.position, "R_c_err": s.position_err, "W": s.width, "W_err": s.width_err,
            "surface_status": s.status,
            "h_top": a.position, "h_top_err": a.position_err, "W_c": a.width, "W_c_err": a.width_err,
            "axis_status": a.status,
            "m": self.m, "m_err": self.m_err, "bands": self.bands, "burn_in": self.burn_in,
            "stationary": self.stationary, "wall_fraction": self.wall_fraction,
            "bands_per_second": (self.bands / tot) if tot > 0 else float("nan"),
        }

    def to_dict(self) -> dict:
        """Everything, JSON-ready (arrays as lists)."""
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


class Simulation:
    """A resumable run of the band dynamics.

    Parameters
    ----------
    scene : Scene
    engine : str or Engine
    seed : int, SeedSequence or None
    observe : iterable of {"omega", "occurrence", "ends", "costs"}
        What to accumulate; a run pays only for what it measures. ``omega``
        is needed for the fits and ``m``.
    max_blocks : int
        Blocks kept for burn-in and error bars (between ``max_blocks`` and
        ``2 max_blocks`` of them exist at any time).

    Examples
    --------
    >>> sim = Simulation(Scene(split_radius=12, fill_height=6), seed=1)
    >>> sim.run(200)
    >>> res = sim.result()
    >>> res.bands, bool(0.0 <= res.omega.min() <= res.omega.max() <= 1.0)
    (200, True)
    """

    def __init__(self, scene: Scene, engine="scipy", seed=None,
                 observe=("omega", "occurrence", "ends", "costs"), max_blocks: int = 16,
                 ties: str = "share"):
        if ties not in TIE_CONVENTIONS:
            raise ValueError(f"ties must be one of {', '.join(map(repr, TIE_CONVENTIONS))}; "
                             f"got {ties!r}")
        self.ties = ties
        bad = [o for o in observe if o not in OBSERVABLES]
        if bad:
            raise ValueError(f"observe must be among {', '.join(OBSERVABLES)}; got {bad[0]!r}")
        self.scene = scene
        self.engine = get_engine(engine, scene)
        self.engine.check(scene)
        self.engine_name = self.engine.name
        self.observe = tuple(o for o in OBSERVABLES if o in observe)
        self.seedseq = _seed_sequence(seed)
        self.rng = np.random.default_rng(self.seedseq)
        self.xi = self.rng.random(scene.shape)
        self._u_max = scene.u_max()
        self.graph = RadialCutGraph(scene, strength_from_xi(scene, self.xi))
        fields = tuple(f for f in ("omega", "occurrence") if f in self.observe)
        self.acc = BlockAccumulator(scene, fields, max_blocks=max_blocks, band_weight=TIE_WEIGHT)
        self.n = 0
        self.series = {"mean_xi": [], "cost": [], "end_r": [], "end_h": [], "wall": []}
        self.timings = {"solve": 0.0, "refresh": 0.0, "observe": 0.0}
        self._live = ~scene.target_mask()
        self._n_live = int(self._live.sum())
        self._xi_sum = float(np.sum(self.xi[self._live]))
        self.deterministic = scene.disorder == 1.0

    # --- the loop ---------------------------------------------------------------
    def step(self):
        """One band: solve, observe, refresh. Returns the band."""
        t0 = time.perf_counter()
        band = self.engine.solve(self.graph)
        t1 = time.perf_counter()
        sc = self.scene
        s = band.sites
        if self.acc.fields:
            if self.ties == "share":
                share_tied_ends(self.acc, band)
            else:   # the canonical band alone, one-sided on symmetric ties
                self.acc.add_band(s, TIE_WEIGHT)
        self.acc.close_band()
        self.series["cost"].append(band.cost)
        self.series["end_r"].append(band.end[0])
        self.series["end_h"].append(band.end[1])
        self.series.setdefault("open_share", []).append(open_share(band))
        self.series["wall"].append(int(band.touched_wall))
        t2 = time.perf_counter()
        nodes = refresh_sites(sc, s)
        new = self.rng.random(nodes.size)
        flat = self.xi.reshape(-1)
        live = self._live.reshape(-1)[nodes]
        # running sum of xi over live sites: O(band) per step instead of O(lattice)
        self._xi_sum += float(np.sum(new[live]) - np.sum(flat[nodes][live]))
        flat[nodes] = new
        u = strength_rule.from_xi(self._u_max.reshape(-1)[nodes], sc.disorder, new)
        pos = self.graph.update(nodes, u)
        self.engine.notify(pos)
        self.series["mean_xi"].append(self._xi_sum / self._n_live)
        t3 = time.perf_counter()
        self.timings["solve"] += t1 - t0
        self.timings["observe"] += t2 - t1
        self.timings["refresh"] += t3 - t2
        self.n += 1
        return band

    def run(self, bands: int, progress=None, checkpoint: str | None = None,
            checkpoint_every: float = 60.0) -> None:
        """Run ``bands`` more bands (one, if the scene is deterministic and none has run).

        ``progress``: True/False, or None for a tqdm bar only when stderr is a
        terminal. ``checkpoint``: a path written every ``checkpoint_every``
        seconds and at the end, so an interruption loses at most that much.
        """
        bands = int(bands)
        if bands < 0:
            raise ValueError(f"bands must be >= 0, got {bands}")
        if self.deterministic:
            # alpha = 1: every refresh redraws the same strengths; one band is the answer.
            bands = 1 if self.n == 0 and bands > 0 else 0
        if progress is None:
            progress = sys.stderr.isatty()
        bar = None
        if progress and bands > 1:
            from tqdm.auto import tqdm
            bar = tqdm(total=bands, desc="bands", unit="band", leave=False)
        last = time.monotonic()
        try:
            for _ in range(bands):
                self.step()
                if bar is not None:
                    bar.update(1)
                if checkpoint and time.monotonic() - last > checkpoint_every:
                    self.save(checkpoint)
                    last = time.monotonic()
        finally:
            if bar is not None:
                bar.close()
        if checkpoint:
            self.save(checkpoint)

    # --- checkpoints --------------------------------------------------------------
    def save(self, path: str) -> None:
        """Write the complete state to ``path`` (``.npz``) atomically."""
        meta = {"version": __version__, "scene": self.scene.to_dict(),
                "engine": self.engine_name, "observe": list(self.observe), "ties": self.ties, "n": self.n,
                "seed": _seed_record(self.seedseq),
                "rng_state": self.rng.bit_generator.state, "timings": self.timings,
                "series": self.series, "xi_sum": self._xi_sum}
        acc_meta, arrays = self.acc.state()
        meta["acc"] = acc_meta
        write_checkpoint(path, meta, dict(arrays, xi=self.xi))

    @classmethod
    def load(cls, path: str, engine=None) -> "Simulation":
        """Restore a run saved by :meth:`save` (optionally on another engine)."""
        meta, arrays = read_checkpoint(path)
        scene = Scene.from_dict(meta["scene"])
        ss = np.random.SeedSequence(meta["seed"]["entropy"], spawn_key=meta["seed"]["spawn_key"])
        sim = cls.__new__(cls)
        sim.scene = scene
        sim.engine = get_engine(engine or meta["engine"], scene)
        sim.engine.check(scene)
        sim.engine_name = sim.engine.name
        sim.observe = tuple(meta["observe"])
        sim.ties = meta.get("ties", "share")
        sim.seedseq = ss
        sim.rng = np.random.default_rng(ss)
        sim.rng.bit_generator.state = meta["rng_state"]
        sim.xi = np.array(arrays.pop("xi"))
        sim._u_max = scene.u_max()
        sim.graph = RadialCutGraph(scene, strength_from_xi(scene, sim.xi))
        sim.acc = BlockAccumulator.from_state(meta["acc"], arrays, scene=scene)
        sim.n = meta["n"]
        sim.series = {k: list(v) for k, v in meta["series"].items()}
        sim.timings = dict(meta["timings"])
        sim._live = ~scene.target_mask()
        sim._n_live = int(sim._live.sum())
        sim._xi_sum = float(meta["xi_sum"])
        sim.deterministic = scene.disorder == 1.0
        return sim

    # --- analysis -----------------------------------------------------------------
    def result(self) -> SimulationResult:
        """Analyse what has run: burn-in, ensemble fields, fits, errors."""
        sc = self.scene
        if self.n == 0:
            raise ValueError("no bands have run yet")
        costs = np.array(self.series["cost"])
        mean_xi = np.array(self.series["mean_xi"])
        end_r = np.array(self.series["end_r"], dtype=np.int64)
        end_h = np.array(self.series["end_h"], dtype=np.int64)
        # tied ends share the band: its open share, not only its canonical end's kind
        is_open = np.array(self.series.get("open_share") or (end_r > 0), dtype=float)
        notes = []
        if self.deterministic:
            verdicts = {"mean_xi": Stationarity(0, True, 0.0, 1.0, "deterministic (alpha = 1)"),
                        "cost": Stationarity(0, True, 0.0, 1.0, "deterministic (alpha = 1)")}
            notes.append("alpha = 1 is deterministic: a single band is the whole answer")
        else:
            verdicts = {"mean_xi": stationarity(mean_xi, upward_only=True),
                        "cost": stationarity(costs)}
        stationary = all(v.stationary for v in verdicts.values())
        want = max(v.burn_in for v in verdicts.values())
        if not stationary:
            notes.append("not stationary: " + "; ".join(
                f"{k}: {v.reason}" for k, v in verdicts.items() if not v.stationary))
        omega = occurrence = None
        surface = axis = ZoneFit(np.nan, np.nan, np.nan, np.nan, "not_measured")
        m = m_err = np.nan
        n_blocks = 0
        burn_in = want
        bands_used = self.n - want
        if "omega" in self.acc.fields:
            ob, lens, burn_in = self._blocks("omega", want)
            n_blocks = len(ob)
            nb = float(sum(lens))
            total = np.sum(ob, axis=0, dtype=np.int64)
            bw = float(self.acc.band_weight)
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
            _, m_err = block_jackknife(surf_blocks[:, 0], lambda mb, wts: np.dot(wts, mb) / wts.sum(),
                                       weights=w)
            m_err = float(m_err)
            bands_used = int(w.sum())
            if self.deterministic:
                m_err = 0.0
                surface = _exact_errors(surface)
                axis = _exact_errors(axis)
        if "occurrence" in self.acc.fields:
            obk, lens, burn_in = self._blocks("occurrence", want)
            n_blocks = len(obk)
            bands_used = int(sum(lens))
            occurrence = (np.sum(obk, axis=0, dtype=np.int64)
                          / (float(sum(lens)) * self.acc.band_weight))
        tau, neff = {}, {}
        keep = slice(burn_in, None)
        for k, series in (("cost", costs), ("open", is_open), ("end_r", end_r.astype(float)),
                          ("mean_xi", mean_xi)):
            t = integrated_time(series[keep]) if not self.deterministic else 1.0
            tau[k] = t
            neff[k] = (len(series[keep]) / t) if np.isfinite(t) else float("nan")
        if n_blocks and not self.deterministic:
            bl = self.acc.block_len
            worst = np.nanmax([tau[k] for k in ("cost", "open", "end_r")] + [0.0])
            if np.isfinite(worst) and bl < 2 * worst:
                notes.append(f"blocks of {bl} bands are shorter than 2 tau_int = {2 * worst:.0f}: "
                             "error bars may be too small; run more bands")
        keep_series = "costs" in self.observe or "ends" in self.observe
        wall = np.asarray(self.series.get("wall", []), dtype=float)[burn_in:]
        wall_fraction = float(wall.mean()) if wall.size else float("nan")
        if wall_fraction > 0.01:
            notes.append(f"{100 * wall_fraction:.1f}% of bands touched the outer wall "
                         f"r = {sc.r_max}: widen the margin")
        return SimulationResult(
            scene=sc, engine=self.engine_name, seed=_seed_record(self.seedseq),
            version=__version__, bands=self.n, burn_in=int(burn_in), omega=omega,
            occurrence=occurrence, surface=surface, axis=axis, m=m, m_err=m_err,
            costs=costs if "costs" in self.observe else None,
            ends_r=end_r if "ends" in self.observe else None,
            ends_h=end_h if "ends" in self.observe else None,
            kinds_open=(end_r > 0) if keep_series else None,
            mean_xi=mean_xi, stationary=stationary,
            stationarity={k: asdict(v) for k, v in verdicts.items()}, tau_int=tau, n_eff=neff,
            n_blocks=n_blocks, block_len=self.acc.block_len, timings=dict(self.timings),
            deterministic=self.deterministic, wall_fraction=wall_fraction, notes=notes,
            bands_used=bands_used, versions=_versions())

    def _blocks(self, name, want):
        """Blocks after the burn-in; with too few bands for blocks, everything run so far."""
        tiny = self.deterministic or self.n < 2 * self.acc.block_len
        return self.acc.blocks(name, 0 if tiny else want)


def _exact_errors(f: ZoneFit) -> ZoneFit:
    return ZoneFit(f.position, f.width, 0.0 if np.isfinite(f.position) else np.nan,
                   0.0 if np.isfinite(f.width) else np.nan, f.status)


def simulate(scene: Scene, bands: int = 2000, engine="scipy", rng=None,
             observe=("omega", "occurrence", "ends", "costs"), progress=None,
             checkpoint: str | None = None, resume: bool = False,
             max_blocks: int = 16) -> SimulationResult:
    """Run the self-organised band dynamics and analyse the ensemble.

    Parameters
    ----------
    scene : Scene
    bands : int
        Bands in all (burn-in included; it is found and discarded). Ignored
        for ``disorder = 1``, where one band is the whole answer.
    engine : str or Engine
    rng : int, SeedSequence or None
        The seed. ``None`` draws fresh entropy, which the result records.
    observe : iterable
        Subset of ``("omega", "occurrence", "ends", "costs")``.
    progress : bool or None
        tqdm progress bar (None: only on a terminal).
    checkpoint : str, optional
        Path of a checkpoint written during the run; with ``resume=True`` an
        existing checkpoint is continued up to ``bands`` in all.

    Returns
    -------
    SimulationResult

    Examples
    --------
    >>> res = simulate(Scene(split_radius=12, fill_height=6, disorder=1.0), bands=50)
    >>> res.bands, res.deterministic, res.m
    (1, True, 1.0)
    """
    if resume and checkpoint and os.path.exists(checkpoint):
        sim = Simulation.load(checkpoint, engine=engine)
        if sim.scene != scene:
            raise ValueError(f"checkpoint {checkpoint!r} holds another scene: {sim.scene}")
    else:
        sim = Simulation(scene, engine=engine, seed=rng, observe=observe, max_blocks=max_blocks)
    sim.run(max(int(bands) - sim.n, 0), progress=progress, checkpoint=checkpoint)
    return sim.result()


# --- replicas -----------------------------------------------------------------------
def _replica_job(args):
    scene_dict, bands, engine, ss, observe = args
    return simulate(Scene.from_dict(scene_dict), bands=bands, engine=engine, rng=ss,
                    observe=observe, progress=False)


def run_replicas(scene: Scene, bands: int = 2000, replicas: int = 4, engine="scipy", rng=None,
                 jobs: int = 1, observe=("omega", "occurrence", "ends", "costs"),
                 executor=None) -> tuple[dict, list[SimulationResult]]:
    """Independent replicas of one scene (``SeedSequence.spawn`` children), in parallel.

    Parameters
    ----------
    scene : Scene
    bands : int
        Bands per replica.
    replicas : int
    engine : str or Engine
    rng : int, SeedSequence or None
        Root seed; replica ``i`` runs with its ``i``-th spawned child.
    jobs : int
        Local worker processes (a :class:`~shearzone_graph.executor.LocalExecutor`);
        ignored when ``executor`` is given.
    observe : iterable
    executor : Executor, optional
        Where the replicas run (the same executors as sweeps: local pool, Dask).

    Returns
    -------
    combined : dict
        Replica means and standard errors of the headline numbers
        (:func:`combine_replicas`).
    results : list of SimulationResult
        One per replica, in replica order.

    Notes
    -----
    Results do not depend on ``jobs``, the executor or scheduling.
    """
    ss = _seed_sequence(rng)
    children = ss.spawn(int(replicas))
    args = [(scene.to_dict(), bands, engine if isinstance(engine, str) else engine.name, c,
             tuple(observe)) for c in children]
    if executor is None:
        with LocalExecutor(jobs) as ex:
            results = ex.map(_replica_job, args)
    else:
        results = executor.map(_replica_job, args)
    return combine_replicas(results), results


def combine_replicas(results) -> dict:
    """Mean and standard error over replicas of each summary number (NaNs skipped).

    The error is the replicas' spread (:func:`stats.replica_estimate`), the
    calibrated error bar of the package (docs/accuracy.md).
    """
    keys = ["R_c", "W", "h_top", "W_c", "m"]
    out = {"replicas": len(results)}
    for k in keys:
        out[k], out[f"{k}_err"], out[f"{k}_n"] = replica_estimate(
            [r.summary()[k] for r in results])
    return out
