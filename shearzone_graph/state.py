"""The state of a run of the band dynamics, and its checkpoint form.

A :class:`BandState` is everything a run is at one moment: the scene, the
engine, the generator and its seed, the uniform variates ``xi`` behind the
strengths, the graph built from them, the block accumulator of the
observables, the per-band series and the timings. It is set up in one place,
:meth:`BandState.__init__`, whether the run is new (:meth:`BandState.new`) or
continues a checkpoint (:meth:`BandState.from_checkpoint`); how it is saved
is :mod:`shearzone_graph.persist`'s business.

The step that advances it is :func:`shearzone_graph.step.step`; what it
measured is :func:`shearzone_graph.analysis.analyse`.
"""

from __future__ import annotations

import copy

import numpy as np

from .analysis import seed_record
from .engines import engine_identity, get_engine
from .engines.identity import EngineIdentity
from .graph import RadialCutGraph
from .observables import BlockAccumulator
from .observables.registry import DEFAULT_OBSERVE, field_names, observed
from .scene import Scene
from .options import MAX_BANDS, TIE_CONVENTIONS, RunOptions, check_count
from .persist import CheckpointError
from .state_schema import SERIES, TIE_WEIGHT, TIMINGS, check_checkpoint
from .strength import strength_from_xi

__all__ = ["BandState", "seed_sequence", "check_count", "MAX_BANDS", "SERIES", "TIE_WEIGHT",
           "TIE_CONVENTIONS"]


def seed_sequence(rng) -> np.random.SeedSequence:
    """The run's ``SeedSequence`` from an int seed, a SeedSequence or None (fresh entropy).

    Raises
    ------
    ValueError
        ``rng`` is a Generator (a run must record a seed to be reproduced), or
        not an integer >= 0.
    """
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


class BandState:
    """Everything a run of the band dynamics is at one moment.

    Build one with :meth:`new` or :meth:`from_checkpoint`; both go through
    ``__init__``, the one set-up of the derived parts (graph, masks, engine).

    Parameters
    ----------
    scene : Scene
    engine : str or Engine
    seedseq : numpy.random.SeedSequence
        The run's seed (recorded in results).
    rng : numpy.random.Generator
        The generator, at its current position.
    xi : ndarray, shape ``scene.shape``
        Uniform variates behind the strengths.
    acc : BlockAccumulator
    observe : tuple of str
    ties : {"share", "canonical", "outer"}
        How a band whose final step ties between targets enters the fields.
    n : int
        Bands run so far.
    series, timings : dict, optional
    xi_sum : float, optional
        Running sum of ``xi`` over the non-target sites (recomputed if None).
    engine_bands : dict, optional
        Bands computed so far by each engine.
    engine_identities : dict, optional
        ``{name: EngineIdentity.to_dict()}`` of the engines that computed them (a
        checkpoint's record).

    Attributes
    ----------
    graph : RadialCutGraph
        The graph of the current strengths (updated in place by each step).
    u_max : ndarray
        ``u_max[r, h]`` of the scene.
    live : ndarray of bool
        Sites that are not targets (their ``xi`` enters ``mean_xi``).
    deterministic : bool
        ``disorder == 1``: one band is the whole answer.
    """

    def __init__(self, scene: Scene, engine, seedseq: np.random.SeedSequence,
                 rng: np.random.Generator, xi: np.ndarray, acc: BlockAccumulator,
                 observe: tuple, ties: str = "share", n: int = 0, series: dict | None = None,
                 timings: dict | None = None, xi_sum: float | None = None,
                 engine_bands: dict | None = None, engine_identities: dict | None = None):
        self.scene = scene
        self.engine = get_engine(engine, scene)
        self.engine.check(scene)
        #: which release of the engine computes the next bands (docs/api.md, provenance)
        self.identity = engine_identity(self.engine)
        self._identities = {str(k): dict(v) for k, v in (engine_identities or {}).items()}
        self.observe = tuple(observe)
        self.ties = ties
        self.seedseq = seedseq
        self.rng = rng
        self.xi = xi
        self.u_max = scene.u_max()
        self.graph = RadialCutGraph(scene, strength_from_xi(scene, xi))
        self.acc = acc
        self.n = int(n)
        #: the observed observables that record their own per-band series
        self.recorders = tuple(o for o in observed(self.observe) if o.records)
        keys = SERIES + tuple(k for o in self.recorders for k in o.records)
        self.series = {k: list((series or {}).get(k, ())) for k in keys}
        self.timings = {k: float((timings or {}).get(k, 0.0)) for k in TIMINGS}
        self.live = ~scene.target_mask()
        self.n_live = int(self.live.sum())
        self.xi_sum = float(np.sum(xi[self.live])) if xi_sum is None else float(xi_sum)
        self.deterministic = scene.disorder == 1.0
        self.engine_bands = dict(engine_bands or {})

    # --- construction ---------------------------------------------------------------
    @classmethod
    def new(cls, scene: Scene, engine="scipy", seed=None,
            observe=DEFAULT_OBSERVE, max_blocks: int = 16,
            ties: str = "share"):
        """A run at its start: fresh variates drawn from the seed's generator.

        Parameters
        ----------
        scene : Scene
        engine : str or Engine
        seed : int, SeedSequence or None
        observe : iterable of str
            Names in :data:`~shearzone_graph.observables.registry.REGISTRY`.
        max_blocks : int
        ties : {"share", "canonical", "outer"}

        Returns
        -------
        BandState
        """
        # the one check of the run's options (the bands are the caller's: checked on run)
        opts = RunOptions(engine=engine if isinstance(engine, str) else
                          getattr(engine, "name", "engine"), observe=observe, ties=ties,
                          max_blocks=max_blocks)
        observe, ties, max_blocks = opts.observe, opts.ties, opts.max_blocks
        from .sizing import refuse_if_too_large

        # where the run starts, before its variates are drawn (a Scene is valid anywhere)
        refuse_if_too_large(scene, engine if isinstance(engine, str) else
                            getattr(engine, "name", "scipy"), dynamics=True)
        ss = seed_sequence(seed)
        rng = np.random.default_rng(ss)
        xi = rng.random(scene.shape)
        fields = field_names(observe)
        acc = BlockAccumulator(scene, fields, max_blocks=max_blocks, band_weight=TIE_WEIGHT)
        return cls(scene, engine, ss, rng, xi, acc, observe, ties=ties)

    def options(self) -> RunOptions:
        """The run's options as they stand: bands run so far (at least 1), the engine's name,
        what it observes, its tie convention and its block policy.

        Returns
        -------
        RunOptions
        """
        return RunOptions(bands=max(self.n, 1), engine=self.engine.name, observe=self.observe,
                          ties=self.ties, max_blocks=self.acc.max_blocks)

    @classmethod
    def from_checkpoint(cls, meta: dict, arrays: dict, engine=None, where: str = "checkpoint"):
        """The state a checkpoint holds (see :meth:`checkpoint`), on ``engine`` or its own.

        The document and the arrays are checked first
        (:func:`~shearzone_graph.state_schema.check_checkpoint`), before any of them is
        used; they are never changed.

        Parameters
        ----------
        meta : dict
            The checkpoint's JSON document.
        arrays : dict of str to ndarray
        engine : str or Engine, optional
            Continue on this engine instead of the recorded one.
        where : str
            Names the file in error messages.

        Raises
        ------
        CheckpointError
            The document or the arrays do not describe a run (a one-line message naming
            the field).
        """
        check_checkpoint(meta, arrays, where)
        try:
            scene = Scene.from_dict(meta["scene"])
            ss = np.random.SeedSequence(meta["seed"]["entropy"],
                                        spawn_key=tuple(meta["seed"]["spawn_key"]))
            rng = np.random.default_rng(ss)
            rng.bit_generator.state = meta["rng_state"]
            arrays = dict(arrays)
            xi = np.array(arrays.pop("xi"), dtype=np.float64)
            acc = BlockAccumulator.from_state(meta["acc"], arrays, scene=scene)
            opts = RunOptions(engine=str(meta["engine"]), observe=tuple(meta["observe"]),
                              ties=meta["ties"], max_blocks=meta["acc"]["max_blocks"])
            n = check_count("n", meta["n"], 0, MAX_BANDS)
            recorded = {str(k): EngineIdentity.from_dict(v).to_dict()
                        for k, v in meta["engine_identities"].items()}
        except (KeyError, TypeError, ValueError, IndexError) as exc:  # pragma: no cover
            # (what check_checkpoint lets through builds: a failure here is a gap in it)
            raise CheckpointError(f"{where} is damaged: {type(exc).__name__}: {exc}") from None
        if engine is None:   # the recorded engine: one this installation has, for this scene
            try:
                engine = get_engine(meta["engine"], scene)
                engine.check(scene)
            except ValueError as exc:
                raise CheckpointError(f"{where} holds a run on engine {meta['engine']!r}, "
                                      f"which cannot continue it here ({exc}); load it with "
                                      "engine=... to continue on another") from None
        state = cls(scene, engine, ss, rng, xi, acc, opts.observe,
                    ties=opts.ties, n=n,
                    series=meta["series"], timings=meta["timings"], xi_sum=meta["xi_sum"],
                    engine_bands={k: int(v) for k, v in meta["engine_bands"].items()},
                    engine_identities=recorded)
        state.check_resume(where)
        return state

    def __deepcopy__(self, memo) -> "BandState":
        """An independent copy that runs on to the same bands: the graph is copied first, so
        what refers to its live arrays (an engine's cache) refers to the copy's."""
        new = BandState.__new__(BandState)
        memo[id(self)] = new
        copy.deepcopy(self.graph, memo)
        new.__dict__.update(copy.deepcopy(self.__dict__, memo))
        return new

    def check_resume(self, where: str = "checkpoint") -> None:
        """Refuse to continue bands of a plugin engine on another release of it.

        The package's own engines follow the package's version; an engine of another
        distribution whose checkpointed bands were computed by another version of that
        distribution (or by one the checkpoint could not name) would mix two engines
        under one name.

        Parameters
        ----------
        where : str
            Names the file in the message.

        Raises
        ------
        CheckpointError
            Naming both releases (a ``ValueError``).
        """
        was = self._identities.get(self.identity.name)
        if was is None or self.identity.own or self.engine_bands.get(self.identity.name, 0) == 0:
            return
        before = EngineIdentity.from_dict(was)
        if not before.same_release(self.identity):
            raise CheckpointError(f"{where}: its bands were computed by engine "
                                  f"{before.describe()}, and the installed one is "
                                  f"{self.identity.describe()}; continue with that release, "
                                  "or start the run again")

    def checkpoint(self) -> tuple[dict, dict]:
        """The complete state as ``(meta, arrays)``: a JSON document and numeric arrays."""
        from ._version import __version__

        meta = {"version": __version__, "scene": self.scene.to_dict(),
                "engine": self.engine.name, "observe": list(self.observe), "ties": self.ties,
                "n": self.n,
                "seed": seed_record(self.seedseq), "rng_state": self.rng.bit_generator.state,
                "timings": self.timings, "series": self.series, "xi_sum": self.xi_sum,
                "engine_bands": self.engine_bands,
                "engine_identities": self.engine_identities()}
        acc_meta, arrays = self.acc.state()
        meta["acc"] = acc_meta
        return meta, dict(arrays, xi=self.xi)

    # --- what it is ---------------------------------------------------------------
    @property
    def engine_name(self) -> str:
        """The engine the next band is computed with."""
        return self.engine.name

    def engine_identities(self) -> dict:
        """``{name: EngineIdentity.to_dict()}`` of every engine that computed bands so far.

        Returns
        -------
        dict
        """
        out = {name: dict(self._identities.get(name) or {"name": name, "distribution": None,
                                                         "version": None, "package_version": ""})
               for name, k in self.engine_bands.items() if k > 0}
        if self.engine_bands.get(self.identity.name, 0) > 0 or not out:
            out[self.identity.name] = self.identity.to_dict()
        return out

    @property
    def engine_label(self) -> str:
        """The engine(s) that computed the bands so far, e.g. ``scipy`` or ``scipy+incremental``."""
        used = [name for name, k in self.engine_bands.items() if k > 0]
        return "+".join(used) if used else self.engine.name
