"""Sweeps: plan the runs of a grid, execute them somewhere, store each as it finishes.

Planning (:func:`plan_sweep`) turns a :class:`~shearzone_graph.config.SweepGrid`
into :class:`RunSpec` objects in the grid's canonical order. Each run's seed
is a ``SeedSequence`` with the grid's root seed as entropy and the spawn key
``(scene_word, replica)``, where ``scene_word`` is a 64-bit word of the
SHA-256 of the canonical scene JSON. The seed is therefore a function of
*what* is run, not of when or where: results do not depend on scheduling,
on the number of workers, or on the order or extent of the grid (adding a
value to an axis leaves the runs already stored valid, so they are skipped).

Execution goes through one small interface, :class:`Executor`, with two
implementations: :class:`LocalExecutor` (a local process pool, ``--jobs``)
and :class:`DaskExecutor` (a ``distributed`` cluster, ``--scheduler``).
Workers only compute; the calling process alone writes the store, one
transaction per finished run (see :mod:`shearzone_graph.store`), so a sweep
killed at any moment restarts where it stopped.
"""

from __future__ import annotations

import logging
import os
import sys
import time
from dataclasses import dataclass, field
from hashlib import sha256

import numpy as np

from .config import SweepGrid
from .scene import Scene
from .store import ResultStore, _canonical, run_key

__all__ = ["ExecutorError", "RunSpec", "plan_sweep", "execute_run", "run_sweep", "SweepReport", "Executor",
           "LocalExecutor", "DaskExecutor", "make_executor", "scene_word"]

log = logging.getLogger("shearzone_graph.sweep")


class ExecutorError(ValueError):
    """The executor cannot start (no Dask installed, scheduler unreachable)."""


def scene_word(scene: Scene) -> int:
    """A 64-bit word identifying the scene: the first 8 bytes of SHA-256 of its canonical JSON."""
    return int(sha256(_canonical(scene.to_dict()).encode()).hexdigest()[:16], 16)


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

    @property
    def seed_record(self) -> dict:
        return {"entropy": int(self.seed), "spawn_key": [int(k) for k in self.spawn_key]}

    @property
    def key(self) -> str:
        return run_key(self.scene, self.bands, self.seed_record, self.engine)

    def seed_sequence(self) -> np.random.SeedSequence:
        return np.random.SeedSequence(self.seed, spawn_key=tuple(self.spawn_key))

    def to_dict(self) -> dict:
        """The resolved configuration stored with the result (plain JSON)."""
        return {"scene": self.scene.to_dict(), "bands": self.bands, "engine": self.engine,
                "seed": self.seed_record, "replica": self.replica, "values": dict(self.values)}

    @classmethod
    def from_dict(cls, d: dict) -> "RunSpec":
        return cls(Scene.from_dict(d["scene"]), int(d["bands"]), d["engine"],
                   int(d["seed"]["entropy"]), tuple(d["seed"]["spawn_key"]),
                   int(d.get("replica", 0)), dict(d.get("values", {})))

    def describe(self) -> str:
        s = self.scene
        return (f"R_s={s.split_radius} H={s.fill_height} alpha={s.disorder:g} {s.paths} "
                f"stencil={s.stencil} {s.cost_rule} refresh={s.refresh} bands={self.bands} "
                f"engine={self.engine} replica={self.replica}")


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
                      progress=False)
    return spec, result, time.perf_counter() - t0


# --- executors ------------------------------------------------------------------------------
class Executor:
    """Where runs are computed. ``imap_unordered(fn, items)`` yields ``(item, value, error)``
    as each finishes, in any order; exactly one of ``value``/``error`` is ``None``."""

    name = "executor"

    def imap_unordered(self, fn, items):  # pragma: no cover - interface
        raise NotImplementedError

    def close(self) -> None:
        return None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def available_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


class LocalExecutor(Executor):
    """A local process pool of ``jobs`` workers; ``jobs=1`` computes in this process."""

    name = "local"

    def __init__(self, jobs: int | None = None):
        self.jobs = max(1, int(jobs or available_cpus()))
        self._pool = None

    def imap_unordered(self, fn, items):
        items = list(items)
        if self.jobs == 1 or len(items) <= 1:
            for it in items:
                try:
                    v = fn(it)
                except Exception as exc:  # noqa: BLE001 - reported per run by the caller
                    yield it, None, exc
                else:
                    yield it, v, None
            return
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # Not fork: this process may hold threads (tqdm's monitor, BLAS, Dask),
        # and forking a threaded process can deadlock. The fork server imports
        # the package once and forks clean workers from it.
        if "forkserver" in multiprocessing.get_all_start_methods():
            ctx = multiprocessing.get_context("forkserver")
            ctx.set_forkserver_preload(["shearzone_graph.sweep", "shearzone_graph.dynamics"])
        else:  # pragma: no cover - Windows, macOS without forkserver
            ctx = multiprocessing.get_context("spawn")
        self._pool = ProcessPoolExecutor(max_workers=min(self.jobs, len(items)), mp_context=ctx)
        try:
            futs = {self._pool.submit(fn, it): it for it in items}
            for f in as_completed(futs):
                exc = f.exception()
                yield futs[f], (None if exc else f.result()), exc
        except BaseException:
            # interrupted (Ctrl-C, SIGTERM) or closed early: stop the workers now rather
            # than let them finish runs whose results nobody will store
            self._terminate()
            raise
        finally:
            if self._pool is not None:
                self._pool.shutdown(wait=True, cancel_futures=True)
                self._pool = None

    def _terminate(self) -> None:
        pool = self._pool
        if pool is None:
            return
        for proc in list(getattr(pool, "_processes", {}).values()):
            if proc.is_alive():
                proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        self._pool = None

    def close(self) -> None:
        self._terminate()

    def describe(self) -> str:
        return f"local process pool, {self.jobs} worker(s)"


class DaskExecutor(Executor):
    """A Dask ``distributed`` cluster at ``address`` (or an existing ``client``).

    The workers need shearzone-graph installed (same version: the version is
    part of every run's key). Needs the ``dask`` extra.
    """

    name = "dask"

    def __init__(self, address: str | None = None, client=None, timeout: str = "20s"):
        try:
            import distributed
        except ImportError:
            raise ExecutorError("--scheduler needs Dask: pip install 'shearzone-graph[dask]' "
                                "(or pip install 'dask[distributed]')") from None
        self._distributed = distributed
        self._own = client is None
        if client is None:
            try:
                client = distributed.Client(address, timeout=timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ExecutorError(f"--scheduler: cannot connect to {address!r} ({exc})") \
                    from None
        self.client = client
        self.address = address or getattr(client.scheduler, "address", "?")

    def imap_unordered(self, fn, items):
        items = list(items)
        if not items:
            return
        # pure=False: two equal specs are still two tasks (never merged by Dask).
        futs = [self.client.submit(fn, it, pure=False) for it in items]
        index = {f.key: it for f, it in zip(futs, items)}
        try:
            for f in self._distributed.as_completed(futs):
                try:
                    v = f.result()
                except Exception as exc:  # noqa: BLE001 - reported per run by the caller
                    yield index[f.key], None, exc
                else:
                    yield index[f.key], v, None
                f.release()
        finally:
            for f in futs:
                if not f.done():
                    f.cancel()

    def close(self) -> None:
        if self._own:
            self.client.close()

    def describe(self) -> str:
        return f"Dask cluster at {self.address}"


def make_executor(jobs: int | None = None, scheduler: str | None = None) -> Executor:
    """The executor the CLI flags ask for: Dask if ``scheduler`` is given, else local."""
    if scheduler:
        return DaskExecutor(scheduler)
    return LocalExecutor(jobs)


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


def run_sweep(grid_or_specs, store: ResultStore, executor: Executor | None = None,
              progress: bool | None = None, source: str | None = None) -> SweepReport:
    """Run every planned run that ``store`` does not hold yet; store each as it finishes.

    Parameters
    ----------
    grid_or_specs : SweepGrid or list of RunSpec
    store : ResultStore
    executor : Executor, optional
        Default: :class:`LocalExecutor` with one worker per available CPU.
    progress : bool or None
        tqdm bar over runs; None shows it only when stderr is a terminal.
    source : str, optional
        Recorded in each run's stored configuration (the grid file).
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
            if bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    report.seconds = time.perf_counter() - t0
    return report
