"""Sweeps: plan the runs of a grid, execute them somewhere, store each as it finishes.

Planning (:func:`plan_sweep`) turns a :class:`~shearzone_graph.config.SweepGrid`
into :class:`RunSpec` objects in the grid's canonical order. Each run's seed
is a ``SeedSequence`` with the grid's root seed as entropy and the spawn key
``(scene_word, replica)``, where ``scene_word`` is a 64-bit word of the
SHA-256 of the canonical scene JSON. The seed is therefore a function of
*what* is run, not of when or where: results do not depend on scheduling,
on the number of workers, or on the order or extent of the grid (adding a
value to an axis leaves the runs already stored valid, so they are skipped).

Execution goes through the one executor interface of
:mod:`shearzone_graph.executor`: :class:`LocalExecutor` (a local process pool,
``--jobs``) or :class:`DaskExecutor` (a ``distributed`` cluster, ``--scheduler``).
Workers only compute; the calling process alone writes the store, one
transaction per finished run (see :mod:`shearzone_graph.store`), so a sweep
killed at any moment restarts where it stopped.
"""

from __future__ import annotations

import logging
import sys
import time
from dataclasses import dataclass, field
from hashlib import sha256
from typing import Callable

import numpy as np

from .config import SweepGrid
# The executors live in their own module; they are re-exported here because a
# sweep is where most callers meet them.
from .executor import DaskExecutor, Executor, ExecutorError, LocalExecutor, make_executor
from .persist import canonical_json
from .scene import Scene
from .store import ResultStore, run_key

__all__ = ["ExecutorError", "RunSpec", "plan_sweep", "plan_against", "SweepPlan", "execute_run",
           "run_sweep", "SweepReport", "Executor",
           "LocalExecutor", "DaskExecutor", "make_executor", "scene_word", "check_room",
           "store_bytes"]

log = logging.getLogger("shearzone_graph.sweep")


def scene_word(scene: Scene) -> int:
    """A 64-bit word identifying the scene: the first 8 bytes of SHA-256 of its canonical JSON."""
    return int(sha256(canonical_json(scene.to_dict()).encode()).hexdigest()[:16], 16)


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep, complete enough to be computed anywhere.

    ``seed`` is the root entropy and ``spawn_key`` the run's spawn key; the
    run's generator is ``SeedSequence(seed, spawn_key=spawn_key)``.
    """

    scene: Scene
    bands: int
    engine: str
    seed: int
    spawn_key: tuple
    replica: int = 0
    values: dict = field(default_factory=dict, compare=False)
    #: Run options that differ from the defaults (``RunOptions.key_fields``): part of the key.
    options: dict = field(default_factory=dict)

    @property
    def seed_record(self) -> dict:
        return {"entropy": int(self.seed), "spawn_key": [int(k) for k in self.spawn_key]}

    @property
    def release(self) -> dict | None:
        """``{"distribution", "version"}`` of a plugin engine installed here, else None (the
        package's own engines follow the package version, already in the key)."""
        from .engines import engine_identity

        ident = engine_identity(self.engine)
        if ident.own or ident.distribution is None:
            return None
        return {"distribution": ident.distribution, "version": ident.version}

    @property
    def key(self) -> str:
        return run_key(self.scene, self.bands, self.seed_record, self.engine,
                       options=self.options, release=self.release)

    @property
    def base_key(self) -> str:
        """The key without the engine's release: the same run by any release of the engine."""
        return run_key(self.scene, self.bands, self.seed_record, self.engine,
                       options=self.options)

    def seed_sequence(self) -> np.random.SeedSequence:
        return np.random.SeedSequence(self.seed, spawn_key=tuple(self.spawn_key))

    def to_dict(self) -> dict:
        """The resolved configuration stored with the result (plain JSON)."""
        d = {"scene": self.scene.to_dict(), "bands": self.bands, "engine": self.engine,
             "seed": self.seed_record, "replica": self.replica, "values": dict(self.values)}
        if self.options:
            d["options"] = dict(self.options)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "RunSpec":
        return cls(Scene.from_dict(d["scene"]), int(d["bands"]), d["engine"],
                   int(d["seed"]["entropy"]), tuple(d["seed"]["spawn_key"]),
                   int(d.get("replica", 0)), dict(d.get("values", {})),
                   dict(d.get("options", {})))

    def describe(self) -> str:
        """The run in one line: the scene's description, then length, engine and replica."""
        return (f"{self.scene.describe()}; {self.bands} bands, engine {self.engine}, "
                f"replica {self.replica}")


def plan_sweep(grid: SweepGrid) -> list[RunSpec]:
    """Every run of ``grid`` in canonical order, each with its seed.

    Examples
    --------
    >>> from shearzone_graph.config import sweep_grid
    >>> g = sweep_grid({"sweep": {"R_s": 20, "H": [5, 10], "bands": 50, "replicas": 2}})
    >>> specs = plan_sweep(g)
    >>> len(specs), specs[0].spawn_key[1], specs[1].spawn_key[1]
    (4, 0, 1)
    >>> specs[0].spawn_key[0] == specs[1].spawn_key[0] != specs[2].spawn_key[0]
    True
    """
    return [RunSpec(p.scene, p.bands, p.engine, grid.seed, (scene_word(p.scene), p.replica),
                    p.replica, p.values) for p in grid.points()]


def execute_run(spec: dict):
    """Compute one run (in a worker). Takes and returns plain, picklable objects.

    Returns ``(spec_dict, result, wall_seconds)``.
    """
    from .dynamics import simulate

    rs = RunSpec.from_dict(spec)
    t0 = time.perf_counter()
    result = simulate(rs.scene, bands=rs.bands, engine=rs.engine, rng=rs.seed_sequence(),
                      progress=False, **rs.options)
    return spec, result, time.perf_counter() - t0


def store_bytes(specs) -> int:
    """About how many bytes ``specs`` take in a store, generously: two ``.npy`` fields of the
    lattice, five per-band series, the JSON records, and half again for SQLite's pages."""
    total = 0
    for s in specs:
        fields = 2 * (128 + 8 * s.scene.n_sites)
        series = 5 * (128 + 8 * s.bands) + 24 * s.bands
        total += (fields + series + 16384) * 3 // 2
    return total


def check_room(path, specs) -> None:
    """Refuse, before any run is computed, a sweep whose runs cannot fit where its store is:
    the free space of the store's file system, and the process's file size limit.

    Raises
    ------
    StoreError
        Naming the store, what the runs need and what there is.
    """
    import os
    import resource
    from pathlib import Path

    from .store import StoreError

    if not specs:
        return
    need = store_bytes(specs)
    runs = ("the run to compute needs" if len(specs) == 1
            else f"the {len(specs)} runs to compute need")
    p = Path(path)
    folder = p.parent if str(p.parent) else Path(".")
    while not folder.exists() and folder != folder.parent:
        folder = folder.parent
    def size(b) -> str:
        for unit, k in (("GiB", 2 ** 30), ("MiB", 2 ** 20)):
            if b >= k:
                return f"{b / k:.1f} {unit}"
        return f"{b / 1024:.0f} KiB"

    try:
        st = os.statvfs(folder)
        free = st.f_bavail * st.f_frsize
    except OSError:
        free = None
    if free is not None and need > free:
        raise StoreError(f"store {str(p)!r}: {runs} about "
                         f"{size(need)}, and its file system has {size(free)} free; free some "
                         "space or give another --store (nothing was run)")
    soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    have = p.stat().st_size if p.is_file() else 0
    if soft != resource.RLIM_INFINITY and have + need > soft:
        raise StoreError(f"store {str(p)!r}: {runs} about "
                         f"{size(need)}, more than the file size limit of this process "
                         f"({size(soft)}, ulimit -f) allows; nothing was run")


# --- the sweep ------------------------------------------------------------------------------
@dataclass
class SweepPlan:
    """The planned runs against a store: what is stored, what another engine release made.

    ``stored``: specs whose row is there; ``other_release``: ``(spec, old key, what made
    it)`` for a run stored by another release of its (plugin) engine; ``todo``: specs to
    run (with ``reuse``, the other releases' rows count as stored and are not in it).
    """

    stored: list = field(default_factory=list)
    other_release: list = field(default_factory=list)
    todo: list = field(default_factory=list)
    reuse: bool = False

    def describe_other(self) -> str:
        """``N made by another engine release (heapq 0.1.0, this is 0.2.0): rerun``, or ``""``."""
        if not self.other_release:
            return ""
        spec, _, made = self.other_release[0]
        rel = spec.release or {}
        now = " ".join(str(v) for v in (rel.get("distribution"), rel.get("version")) if v)
        what = (f"{made}, this is {now}" if made else f"no release recorded, this is {now}")
        return (f"{len(self.other_release)} made by another release of the engine ({what}): "
                + ("reused, as asked" if self.reuse else "rerun"))


def plan_against(specs: list[RunSpec], store: ResultStore, reuse: bool = False) -> SweepPlan:
    """Sort ``specs`` into stored, made by another engine release, and to run.

    Parameters
    ----------
    specs : list of RunSpec
    store : ResultStore
    reuse : bool
        Count a run stored by another release of its engine as stored (not rerun).

    Returns
    -------
    SweepPlan
    """
    plan = SweepPlan(reuse=reuse)
    keys = store.keys()
    bases = store.base_keys()
    seen = set()
    for s in specs:
        k = s.key
        if k in keys or k in seen:
            plan.stored.append(s)
            continue
        old = bases.get(s.base_key)
        if old is not None and old[0] != k:
            made = " ".join(str(v) for v in old[2:] if v)
            plan.other_release.append((s, old[0], made))
            if reuse:
                continue
        seen.add(k)
        plan.todo.append(s)
    return plan


@dataclass
class SweepReport:
    planned: int = 0
    skipped: int = 0
    done: int = 0
    failed: list = field(default_factory=list)
    seconds: float = 0.0
    #: runs stored by another release of their engine: rerun (replaced), or reused
    rerun_other_release: int = 0
    reused_other_release: int = 0

    @property
    def ok(self) -> bool:
        return not self.failed


def run_sweep(grid_or_specs: SweepGrid | list[RunSpec], store: ResultStore,
              executor: Executor | None = None,
              progress: bool | None = None, source: str | None = None,
              on_stored: Callable[[RunSpec], None] | None = None,
              reuse_other_releases: bool = False) -> SweepReport:
    """Run every planned run that ``store`` does not hold yet; store each as it finishes.

    Parameters
    ----------
    grid_or_specs : SweepGrid or list of RunSpec
        What to run: a parsed grid (:func:`sweep_grid`) or planned runs.
    store : ResultStore
        Where finished runs go (one transaction each); runs it holds are skipped.
    executor : Executor, optional
        Default: :class:`LocalExecutor` with one worker per available CPU.
    progress : bool or None
        A tqdm bar over runs; None shows it only when stderr is a terminal.
    source : str, optional
        Recorded in each run's stored configuration (the grid file).
    on_stored : callable, optional
        Called with each run's spec right after the run is stored (in this process).
    reuse_other_releases : bool
        A run stored by another release of its (plugin) engine is reused; by default it
        is run again and its row replaced (:func:`plan_against`).

    Returns
    -------
    SweepReport
        Runs planned, skipped (already stored), run and failed, and the time taken.
    """
    t0 = time.perf_counter()
    specs = plan_sweep(grid_or_specs) if isinstance(grid_or_specs, SweepGrid) \
        else list(grid_or_specs)
    report = SweepReport(planned=len(specs))
    plan = plan_against(specs, store, reuse=reuse_other_releases)
    todo = plan.todo
    report.skipped = len(specs) - len(todo)
    replaces = {} if plan.reuse else {s.key: old for s, old, _ in plan.other_release}
    if plan.reuse:
        report.reused_other_release = len(plan.other_release)
    else:
        report.rerun_other_release = len(plan.other_release)
    log.info("%d runs planned: %d already stored, %d to run", len(specs), report.skipped,
             len(todo))
    if plan.other_release:
        log.info("%s", plan.describe_other())
    if not todo:
        report.seconds = time.perf_counter() - t0
        return report
    executor = executor or LocalExecutor()
    if progress is None:
        progress = sys.stderr.isatty()
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=len(todo), desc="runs", unit="run")
    by_key = {s.key: s for s in todo}
    try:
        for item, value, error in executor.imap_unordered(execute_run,
                                                          [s.to_dict() for s in todo]):
            spec = RunSpec.from_dict(item)
            if error is not None:
                log.error("run failed: %s: %s: %s", spec.describe(), type(error).__name__,
                          error)
                report.failed.append((spec, repr(error)))
            else:
                _, result, wall = value
                cfg = spec.to_dict()
                if source:
                    cfg["grid"] = source
                key = spec.key
                assert key in by_key, "worker returned a run that was not asked for"
                ran = (getattr(result, "engine_identities", None) or {}).get(spec.engine, {})
                rel = spec.release
                if rel and (ran.get("distribution"), ran.get("version")) != (
                        rel["distribution"], rel["version"]):
                    # a worker (another machine) with another release: not this run's key
                    why = (f"the worker ran engine {spec.engine} from {ran.get('distribution')} "
                           f"{ran.get('version')}, this process has {rel['distribution']} "
                           f"{rel['version']}")
                    log.error("run failed: %s: %s", spec.describe(), why)
                    report.failed.append((spec, why))
                    if bar is not None:
                        bar.update(1)
                    continue
                store.put(key, result, cfg, wall_seconds=wall, values=spec.values,
                          base_key=spec.base_key, replaces=replaces.get(key))
                report.done += 1
                log.info("stored %s (%.1f s)", spec.describe(), wall)
                if on_stored is not None:
                    on_stored(spec)
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    report.seconds = time.perf_counter() - t0
    return report
