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

__all__ = ["ExecutorError", "RunSpec", "plan_sweep", "execute_run", "run_sweep", "SweepReport", "Executor",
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
    def key(self) -> str:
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
class SweepReport:
    planned: int = 0
    skipped: int = 0
    done: int = 0
    failed: list = field(default_factory=list)
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed


def run_sweep(grid_or_specs: SweepGrid | list[RunSpec], store: ResultStore,
              executor: Executor | None = None,
              progress: bool | None = None, source: str | None = None,
              on_stored: Callable[[RunSpec], None] | None = None) -> SweepReport:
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

    Returns
    -------
    SweepReport
        Runs planned, skipped (already stored), run and failed, and the time taken.
    """
    t0 = time.perf_counter()
    specs = plan_sweep(grid_or_specs) if isinstance(grid_or_specs, SweepGrid) \
        else list(grid_or_specs)
    report = SweepReport(planned=len(specs))
    stored = store.keys()
    todo = []
    seen = set()
    for s in specs:
        k = s.key
        if k in stored or k in seen:
            report.skipped += 1
        else:
            seen.add(k)
            todo.append(s)
    log.info("%d runs planned: %d already stored, %d to run", len(specs), report.skipped,
             len(todo))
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
                store.put(key, result, cfg, wall_seconds=wall, values=spec.values)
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
