"""Replicas on both cores: ``python -m benchmarks replicas [--replicas 4] [--pairs 3]``.

``run_replicas`` (independent replicas of one scene, through the sweep
executor) is timed with 1 job and with ``--jobs`` jobs, alternately
(``--pairs`` pairs), so both see the same load: the speed-up is the median of
the paired ratios ``t(1 job) / t(jobs)``. Each timed call starts its own pool
(as ``run_replicas`` does), so worker start-up is included; the pool's fork
server is started once, before the timing. The replicas' results are checked to
be identical whatever the number of jobs. A control (pure-Python CPU tasks on
the same pool, 1 job against ``--jobs``) says what parallelism the shared
machine gives at that moment.
"""

from __future__ import annotations

import json
import time

import numpy as np

from .machine import add_scene, finish, progress, start


def build_parser(prog: str | None = None):
    """The parser of ``python -m benchmarks replicas``."""
    from shearzone_graph.cli.kit import Parser, int_at_least, tool_prog
    from shearzone_graph.engines import registered

    ap = Parser(prog=prog or tool_prog("python -m benchmarks replicas"),
                description=__doc__.split("\n\n")[1])
    add_scene(ap, split_radius=300, fill_height=150)
    ap.add_argument("--bands", type=int_at_least(1), default=1000, metavar="N",
                    help="bands per replica")
    ap.add_argument("--replicas", type=int_at_least(1), default=4, metavar="N")
    ap.add_argument("--jobs", type=int_at_least(2), default=2, metavar="J",
                    help="worker processes timed against 1 (default 2)")
    ap.add_argument("--pairs", type=int_at_least(1), default=3, metavar="N",
                    help="alternating (1 job, J jobs) pairs")
    ap.add_argument("--engine", default="incremental", choices=registered(), metavar="NAME")
    ap.add_argument("--seed", type=int_at_least(0), default=2007, metavar="N")
    ap.add_argument("--out", default=None, metavar="DIR",
                    help="folder for bench_replicas.json (checked before any work)")
    return ap


def spin(n: int) -> float:
    """A pure-Python CPU task (the control); returns its process CPU time."""
    t = time.process_time()
    s = 0
    for i in range(n):
        s += i * i
    return time.process_time() - t


def control(jobs: int, tasks: int, n: int = 5_000_000) -> dict:
    """What the machine gives a pool now: ``tasks`` CPU-bound tasks with 1 and ``jobs`` jobs."""
    from shearzone_graph.executor import LocalExecutor

    t = time.perf_counter()
    with LocalExecutor(1) as ex:
        ex.map(spin, [n] * tasks)
    one = time.perf_counter() - t
    t = time.perf_counter()
    with LocalExecutor(jobs) as ex:
        ex.map(spin, [n] * tasks)
    many = time.perf_counter() - t
    return {"tasks": tasks, "iterations": n, "time_1_job_s": one, "time_jobs_s": many,
            "speedup": one / many}


def _fingerprint(results) -> list:
    return [(r.summary().get("R_c"), r.summary().get("W"), float(np.sum(r.costs)))
            if hasattr(r, "costs") else repr(r.summary()) for r in results]


def run(args, prog: str, argv) -> int:
    """Time ``run_replicas`` with 1 and ``--jobs`` jobs, paired; ``argv`` is recorded."""
    from shearzone_graph.dynamics import run_replicas

    out, scene, info = start(args)
    print(f"scene {scene.describe()}; {args.replicas} replicas of {args.bands} bands, "
          f"engine {args.engine}", flush=True)
    # warm: compiled kernels loaded here, and the pool's fork server started (once per
    # session: every later pool forks its workers from it)
    run_replicas(scene, bands=2, replicas=1, engine=args.engine, rng=0, jobs=1)
    run_replicas(scene, bands=2, replicas=args.jobs, engine=args.engine, rng=0, jobs=args.jobs)
    times = {1: [], args.jobs: []}
    prints = {}
    for p in range(args.pairs):
        for jobs in (1, args.jobs):
            progress(prog, f"pair {p + 1} of {args.pairs}: {jobs} job(s)")
            t = time.perf_counter()
            _, res = run_replicas(scene, bands=args.bands, replicas=args.replicas,
                                  engine=args.engine, rng=args.seed, jobs=jobs)
            times[jobs].append(time.perf_counter() - t)
            prints.setdefault(jobs, _fingerprint(res))
            print(f"  pair {p + 1}: {jobs} job(s) {times[jobs][-1]:7.2f} s", flush=True)
    ctl = control(args.jobs, args.replicas)
    print(f"control (pure CPU tasks, same pool): speed-up {ctl['speedup']:.2f} with "
          f"{args.jobs} jobs", flush=True)
    ratios = [a / b for a, b in zip(times[1], times[args.jobs])]
    same = prints[1] == prints[args.jobs]
    speedup = float(np.median(ratios))
    print(f"speed-up with {args.jobs} jobs over 1 (median of {args.pairs} paired ratios): "
          f"{speedup:.2f}; results identical: {'yes' if same else 'NO'}", flush=True)
    finish(info)
    doc = {"command": " ".join([prog] + list(argv or [])), "machine": info,
           "scene": scene.to_dict(), "engine": args.engine, "bands": args.bands,
           "replicas": args.replicas, "jobs": args.jobs,
           "times_1_job_s": times[1], "times_jobs_s": times[args.jobs],
           "paired_speedups": ratios, "speedup": speedup, "identical": same,
           "control": ctl,
           "cores_usable": info["cores_usable"], "load_average_end": info["load_average_end"]}
    if out is not None:
        (out / "bench_replicas.json").write_text(json.dumps(doc, indent=1, default=float))
        print(f"wrote {out / 'bench_replicas.json'}")
    return 0 if same else 1


__all__ = ["build_parser", "run"]
