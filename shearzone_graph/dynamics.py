"""Self-organised dynamics: the ensemble of bands that makes the shear zone.

Each step finds the minimal band, records what was asked for, and redraws the
strengths on the band and its neighbourhood (the scene's ``refresh`` rule),
rewriting only the affected arcs of the graph in place. The average over
bands after a burn-in is the angular-velocity field.

The parts live in their own modules: the state of a run
(:mod:`shearzone_graph.state`), the one band step (:mod:`shearzone_graph.step`)
and the analysis into a result (:mod:`shearzone_graph.analysis`). This module
drives them: :class:`Simulation` (a resumable run with checkpoints),
:func:`simulate` and :func:`run_replicas`.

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
import warnings
from typing import TYPE_CHECKING, Iterable, NamedTuple

import numpy as np

from ._signals import held, interrupt_behind
from .analysis import SimulationResult, analyse, combine_replicas
from .band import Band
from .executor import LocalExecutor
from .persist import read_checkpoint, write_checkpoint
from .rules import refresh_rule
from .scene import Scene
from .options import DEFAULT_OBSERVE, MAX_BANDS, TIE_CONVENTIONS, RunOptions, check_count
from .state import TIE_WEIGHT, BandState, seed_sequence
from .step import step as band_step

if TYPE_CHECKING:  # pragma: no cover
    from ._typing import ProgressLike, SeedLike
    from .engines.base import EngineLike
    from .executor import Executor

__all__ = ["simulate", "Simulation", "SimulationResult", "refresh_sites", "run_replicas",
           "ReplicaRun", "RunOptions", "combine_replicas", "TIE_WEIGHT", "TIE_CONVENTIONS"]

class _Unset:
    """The default of a deprecated argument: not given."""

    def __repr__(self) -> str:
        return "<not given>"


_UNSET = _Unset()


def refresh_sites(scene: Scene, sites: np.ndarray) -> np.ndarray:
    """Flat node numbers (sorted, unique) whose strengths the scene's refresh rule redraws.

    The same as ``rules.refresh_rule(scene.refresh).sites(scene, sites)``.
    """
    return refresh_rule(scene.refresh).sites(scene, sites)


class Simulation:
    """A resumable run of the band dynamics, with checkpoints.

    A :class:`~shearzone_graph.state.BandState` driven by the one band step
    (:func:`shearzone_graph.step.step`).

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    engine : str or Engine
        A registered engine name, ``"auto"`` or an instance; every engine gives
        the same bands.
    rng : int, SeedSequence or None
        The seed (``None`` draws fresh entropy, which the result records); the same name
        as in :func:`simulate`, :func:`run_replicas` and ``strength_field``.
    observe : iterable of {"omega", "occurrence", "ends", "costs"}
        What to accumulate; a run pays only for what it measures. ``omega``
        is needed for the fits and ``m``.
    max_blocks : int
        Blocks kept for burn-in and error bars (between ``max_blocks`` and
        ``2 max_blocks`` of them exist at any time).
    ties : {"share", "canonical", "outer"}
        A band whose final step ties between ``k`` targets counts ``1/k`` for
        each (``share``, tie-symmetric, the default), only its canonical end, or
        only the last.
    state : BandState, optional
        Drive this state instead of starting a new run (the other
        parameters are then ignored).
    seed : int, SeedSequence or None
        The old name of ``rng``: deprecated.

    Attributes
    ----------
    state : BandState
        The run; its attributes (``scene``, ``n``, ``xi``, ``graph``,
        ``series``, ``timings`` ...) read through the simulation too.
    notes : list of str
        Messages about this invocation (a resumed checkpoint), added to the
        result's notes.

    Examples
    --------
    >>> sim = Simulation(Scene(split_radius=12, fill_height=6), rng=1)
    >>> sim.run(200)
    >>> res = sim.result()
    >>> res.bands, bool(0.0 <= res.omega.min() <= res.omega.max() <= 1.0)
    (200, True)
    """

    def __init__(self, scene: Scene, *, engine: EngineLike = "scipy", rng: SeedLike = None,
                 observe: Iterable[str] = DEFAULT_OBSERVE, max_blocks: int = 16,
                 ties: str = "share", state: BandState | None = None,
                 seed: SeedLike | object = _UNSET):
        if seed is not _UNSET:
            warnings.warn("Simulation(rng=...) is spelled Simulation(rng=...), as in simulate, "
                          "run_replicas and strength_field", DeprecationWarning, stacklevel=2)
            rng = seed
        self.state = state if state is not None else BandState.new(scene, engine, rng, observe,
                                                                   max_blocks, ties)
        self.notes: list[str] = []
        self.resumed_at: int | None = None

    def __getattr__(self, name):
        # only reached for names the simulation itself lacks: the state's (never the
        # protocol's names, which copy and pickle look up on a half-made simulation)
        if name == "state" or name.startswith("__"):
            raise AttributeError(name)
        return getattr(self.state, name)

    def check_options(self, options: RunOptions, where: str = "checkpoint",
                      remedy: str | None = None) -> None:
        """Refuse to continue this run with other options than its own.

        Parameters
        ----------
        options : RunOptions
            The options asked for; ``bands`` and ``engine`` are free (a run continues up
            to any number of bands, on any engine), ``observe``, ``ties`` and
            ``max_blocks`` must be the run's.
        where : str
            Names the run in the message (``checkpoint 'run.npz'``).
        remedy : str, optional
            What the message ends with (default: ask for the run's value, or give another
            checkpoint).

        Raises
        ------
        ValueError
            One line naming the option, the run's value and the one asked for.
        """
        held = self.state.options()
        for name in ("observe", "ties", "max_blocks"):
            mine, asked = getattr(held, name), getattr(options, name)
            if mine != asked:
                raise ValueError(f"{where} holds a run with {name}={_shown(mine)}, not "
                                 f"{name}={_shown(asked)}; " + (remedy or (
                                     f"ask for {name}={_shown(mine)} to continue it, or "
                                     "give another checkpoint")))

    # --- the loop ---------------------------------------------------------------
    def step(self) -> Band:
        """Run one band: solve, observe, refresh (:func:`shearzone_graph.step.step`).

        Returns
        -------
        Band
            The band just found.
        """
        return band_step(self.state)

    def run(self, bands: int, progress: ProgressLike = None, checkpoint: str | None = None,
            checkpoint_every: float = 60.0) -> None:
        """Run ``bands`` more bands (one, if the scene is deterministic and none has run).

        Parameters
        ----------
        bands : int
            Bands to add.
        progress : bool or None
            A tqdm bar; None shows it only when stderr is a terminal.
        checkpoint : str, optional
            A path written every ``checkpoint_every`` seconds, at the end, and
            when the run is interrupted (SIGINT, SIGTERM or SIGHUP): the signal is held
            until the current band is complete, the checkpoint is written, and
            the signal then acts as it would have (``KeyboardInterrupt`` for
            Ctrl-C).
        checkpoint_every : float
            Seconds between checkpoints.
        """
        bands = check_count("bands", bands, 0, MAX_BANDS)
        if isinstance(checkpoint_every, bool) or not isinstance(checkpoint_every, (int, float)) \
                or not checkpoint_every > 0:
            raise ValueError(f"checkpoint_every must be a number of seconds > 0, "
                             f"got {checkpoint_every!r}")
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
            # a signal waits for the band in progress, then for the checkpoint, then acts
            with held(bool(checkpoint)) as caught:
                for _ in range(bands):
                    self.step()
                    if bar is not None:
                        bar.update(1)
                    if caught:
                        break
                    if checkpoint and time.monotonic() - last > checkpoint_every:
                        self.save(checkpoint)
                        last = time.monotonic()
                if checkpoint:
                    self.save(checkpoint)
        except Exception as exc:
            interrupt = interrupt_behind(exc)
            if interrupt is not None:   # Ctrl-C inside a compiled kernel's call: still Ctrl-C
                raise interrupt from None
            raise
        finally:
            if bar is not None:
                bar.close()

    def run_to(self, bands: int, progress: ProgressLike = None, checkpoint: str | None = None,
               checkpoint_every: float = 60.0) -> int:
        """Run until ``bands`` bands in all have run; returns how many this call ran.

        A run resumed from a checkpoint that already holds ``bands`` or more
        runs none, and says so in :attr:`notes` (and so in the result's
        notes): the result is over every band the checkpoint holds.

        Parameters
        ----------
        bands : int
            Bands wanted in all, burn-in included.
        progress : bool or None
            A tqdm bar; None shows it only when stderr is a terminal.
        checkpoint : str, optional
            As for :meth:`run`.
        checkpoint_every : float
            Seconds between checkpoints.

        Returns
        -------
        int
            Bands this call ran.
        """
        bands = check_count("bands", bands, 1, MAX_BANDS)
        if self.resumed_at is not None and not self.deterministic and self.n >= bands:
            self.notes.append(
                f"the checkpoint already holds {self.n} bands"
                + (f", more than the {bands} asked for; " if self.n > bands else "; ")
                + "none were run, and the result is over all of them")
        before = self.n
        self.run(max(bands - self.n, 0), progress=progress, checkpoint=checkpoint,
                 checkpoint_every=checkpoint_every)
        return self.n - before

    # --- checkpoints --------------------------------------------------------------
    def save(self, path: str) -> None:
        """Write the complete state to ``path`` (an ``.npz`` archive) atomically.

        Parameters
        ----------
        path : str
            The checkpoint file (no pickled objects: arrays and JSON only).
        """
        meta, arrays = self.state.checkpoint()
        write_checkpoint(path, meta, arrays)

    @classmethod
    def load(cls, path: str, engine: EngineLike | None = None) -> Simulation:
        """Restore a run saved by :meth:`save`, optionally continuing on another engine.

        Parameters
        ----------
        path : str
            A checkpoint written by :meth:`save`.
        engine : str or Engine, optional
            Default: the engine the checkpoint was running on. The result
            records every engine that computed bands (``engines``).

        Returns
        -------
        Simulation
            Ready to continue where the checkpoint ended.

        Raises
        ------
        shearzone_graph.persist.CheckpointError
            The file is not a readable shearzone-graph checkpoint, is damaged (a
            checksum does not match) or does not describe one run
            (:func:`~shearzone_graph.state_schema.check_checkpoint`): a one-line
            message naming the file and the field, before any work. The file is
            only read, and never unpickled.
        """
        meta, arrays = read_checkpoint(path)
        st = BandState.from_checkpoint(meta, arrays, engine, where=f"checkpoint {str(path)!r}")
        sim = cls(st.scene, state=st)
        sim.resumed_at = st.n
        return sim

    # --- analysis -----------------------------------------------------------------
    def result(self, min_burn_in: int = 0) -> SimulationResult:
        """Analyse what has run (:func:`shearzone_graph.analysis.analyse`).

        Parameters
        ----------
        min_burn_in : int
            Discard at least this many bands (default: the MSER burn-in alone): an
            integer >= 0 that leaves at least one band.

        Returns
        -------
        SimulationResult
            The fields, fits and errors of the bands after the burn-in.

        Raises
        ------
        ValueError
            ``min_burn_in`` is not an integer >= 0 (``True``, ``2.5``, NaN), or leaves
            none of the bands run; the message names it and its value.
        """
        return analyse(self.state, notes=self.notes, min_burn_in=min_burn_in)


def _shown(value) -> str:
    """An option's value as the user spells it (``observe`` as a tuple of names)."""
    return repr(tuple(value)) if isinstance(value, (list, tuple)) else repr(value)


def simulate(scene: Scene, bands: int = 2000, *args, engine: EngineLike = "scipy",
             rng: SeedLike = None, observe: Iterable[str] = DEFAULT_OBSERVE,
             progress: ProgressLike = None, checkpoint: str | None = None, resume: bool = False,
             max_blocks: int = 16, ties: str = "share",
             options: RunOptions | None = None) -> SimulationResult:
    """Run the self-organised band dynamics and analyse the ensemble.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    bands : int
        Bands in all (burn-in included; it is found and discarded). Ignored
        for ``disorder = 1``, where one band is the whole answer.
    *args
        The old positional spelling (``engine``, ``rng``, ...): deprecated; the arguments
        after ``bands`` are keyword-only.
    engine : str or Engine
        A registered engine name, ``"auto"`` or an instance.
    rng : int, SeedSequence or None
        The seed. ``None`` draws fresh entropy, which the result records.
    observe : iterable
        Subset of ``("omega", "occurrence", "ends", "costs")``.
    progress : bool or None
        A tqdm progress bar (None: only on a terminal).
    checkpoint : str, optional
        Path of a checkpoint written during the run (and on an interrupt);
        with ``resume=True`` an existing checkpoint is continued up to
        ``bands`` in all.
    resume : bool
        Continue ``checkpoint`` if it exists.
    max_blocks : int
        Blocks kept for burn-in and error bars.
    ties : {"share", "canonical", "outer"}
        The tie convention of the fields (:data:`~shearzone_graph.options.TIE_CONVENTIONS`).
    options : RunOptions, optional
        ``bands``, ``engine``, ``observe``, ``ties`` and ``max_blocks`` as one record; given,
        it replaces those arguments.

    Returns
    -------
    SimulationResult
        The fields, fits and errors of the bands after the burn-in. The errors are
        this one run's block jackknife over blocks of at least 4 ``tau_int`` of the
        slowest series; a run too short to hold 8 of them is flagged
        (``error_too_short``, a note), and its errors may be too small
        (docs/accuracy.md). :func:`run_replicas` (what ``shearzone run`` does by
        default) gives errors that do not depend on the run length.

    Examples
    --------
    >>> res = simulate(Scene(split_radius=12, fill_height=6, disorder=1.0), bands=50)
    >>> res.bands, res.deterministic, res.m
    (1, True, 1.0)
    """
    if args:
        names = ("engine", "rng", "observe", "progress", "checkpoint", "resume", "max_blocks")
        if len(args) > len(names):
            raise TypeError(f"simulate() takes at most {2 + len(names)} positional arguments")
        warnings.warn(f"simulate(scene, bands, {', '.join(names[:len(args)])}) by position is "
                      "deprecated: pass them by name", DeprecationWarning, stacklevel=2)
        given = dict(zip(names, args))
        engine, rng = given.get("engine", engine), given.get("rng", rng)
        observe, progress = given.get("observe", observe), given.get("progress", progress)
        checkpoint, resume = given.get("checkpoint", checkpoint), given.get("resume", resume)
        max_blocks = given.get("max_blocks", max_blocks)
    if options is not None:
        if not isinstance(options, RunOptions):
            raise ValueError(f"options must be a RunOptions, got {options!r}")
        bands, engine, observe = options.bands, options.engine, options.observe
        ties, max_blocks = options.ties, options.max_blocks
    bands = check_count("bands", bands, 1, MAX_BANDS)
    # every option checked before a checkpoint is read or a run is set up
    wanted = RunOptions(bands=bands, engine=engine if isinstance(engine, str) else
                        getattr(engine, "name", "engine"), observe=observe, ties=ties,
                        max_blocks=max_blocks)
    if resume and checkpoint and os.path.exists(checkpoint):
        sim = Simulation.load(checkpoint, engine=engine)
        if sim.scene != scene:
            raise ValueError(f"checkpoint {checkpoint!r} holds another scene: {sim.scene}")
        if rng is not None:
            asked = seed_sequence(rng)
            held_seed = (sim.seedseq.entropy, tuple(sim.seedseq.spawn_key))
            if (asked.entropy, tuple(asked.spawn_key)) != held_seed:
                raise ValueError(
                    f"checkpoint {checkpoint!r} holds a run of another seed (entropy "
                    f"{sim.seedseq.entropy}, spawn key {list(sim.seedseq.spawn_key)}), not "
                    f"rng={rng!r}; pass rng=None to continue it, or another checkpoint")
        sim.check_options(wanted, where=f"checkpoint {checkpoint!r}")
    else:
        sim = Simulation(scene, engine=engine, rng=rng, observe=observe, max_blocks=max_blocks,
                         ties=ties)
    sim.run_to(bands, progress=progress, checkpoint=checkpoint)
    return sim.result()


# --- replicas -----------------------------------------------------------------------
def _replica_job(args):
    scene_dict, ss, opts = args
    return simulate(Scene.from_dict(scene_dict), rng=ss, options=RunOptions(**opts),
                    progress=False)


class ReplicaRun(NamedTuple):
    """What :func:`run_replicas` returns; unpacks as ``combined, results``."""

    #: Replica means and standard errors of the headline numbers (:func:`combine_replicas`).
    combined: dict
    #: One :class:`SimulationResult` per replica, in replica order.
    results: list


def run_replicas(scene: Scene, bands: int = 2000, replicas: int = 4, *args,
                 engine: EngineLike = "scipy", rng: SeedLike = None, jobs: int = 1,
                 observe: Iterable[str] = DEFAULT_OBSERVE,
                 executor: Executor | None = None, ties: str = "share", max_blocks: int = 16,
                 options: RunOptions | None = None) -> ReplicaRun:
    """Independent replicas of one scene (``SeedSequence.spawn`` children), in parallel.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    bands : int
        Bands per replica.
    replicas : int
        Number of independent runs.
    *args
        The old positional spelling (``engine``, ``rng``, ``jobs``, ...): deprecated.
    engine : str or Engine
        A registered engine name, ``"auto"`` or an instance.
    rng : int, SeedSequence or None
        Root seed; replica ``i`` runs with its ``i``-th spawned child.
    jobs : int
        Local worker processes (a :class:`~shearzone_graph.executor.LocalExecutor`);
        ignored when ``executor`` is given.
    observe : iterable
        Subset of ``("omega", "occurrence", "ends", "costs")``.
    executor : Executor, optional
        Where the replicas run (the same executors as sweeps: local pool, Dask).
    ties : {"share", "canonical", "outer"}
        The tie convention of the fields.
    max_blocks : int
        Blocks kept for burn-in and error bars, per replica.
    options : RunOptions, optional
        ``bands`` (per replica), ``engine``, ``observe``, ``ties`` and ``max_blocks`` as one
        record; given, it replaces those arguments.

    Returns
    -------
    ReplicaRun
        ``combined`` (replica means and standard errors of the headline numbers,
        :func:`combine_replicas`) and ``results`` (one SimulationResult per replica, in
        replica order); it unpacks as ``combined, results``.

    Notes
    -----
    Results do not depend on ``jobs``, the executor or scheduling.

    With ``jobs > 1`` the workers import the calling script again: call this under
    ``if __name__ == "__main__":`` in a script. A call from a script's top level outside
    that guard runs the replicas in this process instead, with a ``RuntimeWarning``
    (:func:`~shearzone_graph.executor.unguarded_main_call`).
    """
    if args:
        names = ("engine", "rng", "jobs", "observe", "executor")
        if len(args) > len(names):
            raise TypeError(f"run_replicas() takes at most {3 + len(names)} positional "
                            "arguments")
        warnings.warn(f"run_replicas(scene, bands, replicas, {', '.join(names[:len(args)])}) "
                      "by position is deprecated: pass them by name", DeprecationWarning,
                      stacklevel=2)
        given = dict(zip(names, args))
        engine, rng, jobs = given.get("engine", engine), given.get("rng", rng), \
            given.get("jobs", jobs)
        observe, executor = given.get("observe", observe), given.get("executor", executor)
    if options is None:
        options = RunOptions(bands=bands, engine=engine if isinstance(engine, str) else
                             engine.name, observe=observe, ties=ties, max_blocks=max_blocks)
    elif not isinstance(options, RunOptions):
        raise ValueError(f"options must be a RunOptions, got {options!r}")
    replicas = check_count("replicas", replicas, 1, 10**6)
    if executor is None:
        jobs = check_count("jobs", jobs, 1, 10**4)
    ss = seed_sequence(rng)
    children = ss.spawn(replicas)
    jobs_args = [(scene.to_dict(), c, options.to_dict()) for c in children]
    if executor is None:
        with LocalExecutor(jobs) as ex:
            results = ex.map(_replica_job, jobs_args)
    else:
        results = executor.map(_replica_job, jobs_args)
    return ReplicaRun(combine_replicas(results), results)


