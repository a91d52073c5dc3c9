"""Compile once, at install time, what every later process would otherwise compile for itself.

``python -m shearzone_graph._warmup`` (run by ``make venv`` after the install) does two things,
one per core:

- it runs a few bands of every compiled engine on a tiny scene, so numba compiles the kernels
  and writes them to its on-disk cache (``__pycache__`` beside the sources); every later process
  loads them in milliseconds instead of compiling them again (about 15 s of CPU);
- it imports the libraries the package and its tests use, so their byte code is written once
  (the install skips byte-compiling the ~40 000 files of the dependencies; a module is compiled
  when first imported, and processes that start together would each compile it).

The results are thrown away. Nothing here changes what a run computes; a warm-up that fails
(numba missing, say) only leaves the compiling to the first run, so it never fails the install.
"""

from __future__ import annotations

import importlib
import sys
import time
import multiprocessing

#: (engine, paths) pairs whose kernels are compiled, in two halves that share nothing: the
#: first compiles the kernels every engine uses (weights, band rule, observables, the redraw)
#: and the incremental engine (free, then directed: the same kernels, and the repair that the
#: tiny free scene never reaches); the second imports the libraries meanwhile, waits for the
#: shared kernels to be on disk, then compiles the directed sweep.
ENGINE_RUNS = ((("scipy", "free"), ("incremental", "free"), ("incremental", "directed")),
               (("dag-numba", "directed"),))

#: Modules whose byte code is written in the second half (the test extras are optional).
IMPORTS = ("scipy.optimize", "scipy.sparse.csgraph", "scipy.stats", "scipy.integrate", "pandas",
           "matplotlib.pyplot", "networkx", "tqdm", "hypothesis", "pyarrow.parquet", "psutil",
           "dask.distributed", "skimage.graph", "pytest", "xdist",
           # the teaching notebook's run (tests/integration/test_docs.py): the executor and its
           # kernel, which starts in a process of its own
           "jupytext", "nbclient", "ipykernel.ipkernel", "ipykernel.zmqshell",
           "matplotlib_inline.backend_inline")


#: What the fork server of a local pool runs before it forks its workers
#: (:mod:`shearzone_graph._forkserver`): the engines a sweep's "auto" picks, free and directed.
FORKSERVER_RUNS = (("auto", "free"), ("auto", "directed"))


def run_engines(pairs, bands: int = 20) -> list[str]:
    """A few bands of each ``(engine, paths)`` on a tiny scene, analysed as a run is; never
    raises. Returns what ran (or why it did not), for a log line."""
    from .dynamics import simulate
    from .scene import Scene

    done = []
    for engine, paths in pairs:
        t = time.perf_counter()
        try:
            simulate(Scene(split_radius=10, fill_height=6, disorder=0.5, paths=paths),
                     bands=bands, engine=engine, rng=1, progress=False)
            done.append(f"{engine}/{paths} {time.perf_counter() - t:.1f} s")
        except Exception as exc:     # numba missing: that engine is compiled (or refused) later
            done.append(f"{engine}/{paths} skipped ({exc})")
    return done


def _half(k: int, shared_done) -> None:
    t = time.perf_counter()
    done = []
    if k == 1:
        for name in IMPORTS:
            try:
                importlib.import_module(name)
                done.append(name)
            except Exception:       # an optional extra that is not installed
                pass
        shared_done.wait(300)
        done += run_engines(ENGINE_RUNS[1])
    else:
        done += run_engines(ENGINE_RUNS[0][:1])
        shared_done.set()
        done += run_engines(ENGINE_RUNS[0][1:])
    shared_done.set()
    print(f"  warm-up {time.perf_counter() - t:.1f} s: " + ", ".join(done), file=sys.stderr)


def main() -> int:
    t = time.perf_counter()
    ctx = multiprocessing.get_context("spawn")
    shared_done = ctx.Event()
    halves = [ctx.Process(target=_half, args=(k, shared_done)) for k in range(2)]
    for p in halves:
        p.start()
    for p in halves:
        p.join()
    print(f"warm-up: compiled kernels and byte code in {time.perf_counter() - t:.1f} s",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
