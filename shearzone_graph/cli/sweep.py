"""``shearzone sweep``: every point of a TOML grid that the store does not hold yet."""

from __future__ import annotations

import math
from pathlib import Path

from .. import budget
from .kit import check_names, distinct_paths, int_at_least, show_progress, writable_folder

__all__ = ["add_sweep", "cmd_sweep"]


def _scheduler(text: str) -> str:
    """``--scheduler``'s type: the address checked in full before anything is read."""
    import argparse

    from ..executor import scheduler_address

    try:
        return scheduler_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _store_path(args, grid, grid_file: Path) -> Path:
    if args.store:
        return Path(args.store)
    if grid.store:
        p = Path(grid.store)
        return p if p.is_absolute() else grid_file.parent / p
    return Path("results") / f"{grid_file.stem}.sqlite"


def _say_merged(merged: int) -> None:
    """The note on grid points that are one run (ratios rounding to the same ``H``)."""
    if merged > 0:
        print(f"note     {merged} grid point{'s are' if merged > 1 else ' is'} the same run as "
              "another (height_ratio values that round to the same H at a R_s): each run is "
              "computed and stored once, its height_ratio in the store its own H/R_s",
              flush=True)


def cmd_sweep(args) -> int:
    """``shearzone sweep GRID.toml``: 1 if a run failed, else 0."""
    from ..config import sweep_grid
    from ..store import ResultStore
    from ..sweep import (SweepPlan, check_room, make_executor, plan_against, plan_sweep,
                         run_sweep)

    grid_file = Path(args.grid)
    # counted from its axes, and (below) weighed like a run, before any point is planned
    grid = sweep_grid(grid_file, check_points=False)
    store_path = _store_path(args, grid, grid_file)
    check_names(store_path, "--store")
    distinct_paths(reads={"the grid (which this command reads)": grid_file},
                   updates={"--store": store_path})
    reuse = args.reuse_other_engine_releases
    # The store is checked before anything is planned, connected or computed: a damaged or
    # foreign store is refused as it is, and no run is computed only to be lost.
    exists = ResultStore.exists(store_path)
    stored = set()
    if exists:
        with ResultStore(store_path, create=False, readonly=True) as st:
            stored = st.keys()
    if args.dry_run:
        specs = plan_sweep(grid)
        merged = math.prod(len(v) for v in grid.axes.values()) * grid.replicas - len(specs)
        plan = SweepPlan(todo=list(specs), reuse=reuse)
        if exists:
            with ResultStore(store_path, create=False, readonly=True) as st:
                plan = plan_against(specs, st, reuse=reuse)
        todo = {id(s) for s in plan.todo}
        other = {id(s) for s, _, _ in plan.other_release}
        for s in specs:
            word = ("rerun  " if id(s) in todo else "reuse  ") if id(s) in other else (
                "to run " if id(s) in todo else "stored ")
            print(f"{word} {s.describe()}")
        n = len(specs) - len(plan.todo)
        print(f"{len(specs)} runs planned: {n} stored, "
              + (f"{plan.describe_other()}, " if plan.other_release else "")
              + f"{len(plan.todo)} to run; store {store_path}")
        _say_merged(merged)
        return 0
    writable_folder(store_path.parent if str(store_path.parent) else Path("."), "--store")
    # Connect first: an unreachable scheduler must not leave a new, empty store behind.
    with make_executor(jobs=args.jobs, scheduler=args.scheduler) as ex:
        _weigh_sweep(args, grid, ex)
        specs = plan_sweep(grid)
        merged = math.prod(len(v) for v in grid.axes.values()) * grid.replicas - len(specs)
        # room for what is to run, or nothing is run (a run computed into a full disk is lost)
        check_room(store_path, [s for s in specs if s.key not in stored])
        with ResultStore(store_path) as store:
            if args.verbosity >= 0:
                plan = plan_against(specs, store, reuse=reuse)
                n = len(specs) - len(plan.todo)
                print(f"sweep {grid_file}: {len(specs)} runs planned, {n} stored, "
                      + (f"{plan.describe_other()}, " if plan.other_release else "")
                      + f"{len(plan.todo)} to run on {ex.describe()}", flush=True)
                _say_merged(merged)
            rep = run_sweep(specs, store, ex, progress=show_progress(args),
                            source=str(grid_file), reuse_other_releases=reuse)
            total = len(store)
    if args.verbosity >= 0:
        rerun = (f" ({rep.rerun_other_release} made by another release of the engine, rerun)"
                 if rep.rerun_other_release else "")
        reused = (f" ({rep.reused_other_release} made by another release of the engine, "
                  "reused as asked)" if rep.reused_other_release else "")
        print(f"done {rep.done}{rerun}, skipped {rep.skipped}{reused}, failed "
              f"{len(rep.failed)} in {rep.seconds:.1f} s; store {store_path} holds {total} runs")
    return 1 if rep.failed else 0


def _workers(ex) -> int:
    """Runs the executor computes at once (a cluster's threads; 1 if it cannot say)."""
    jobs = getattr(ex, "jobs", None)
    if jobs:
        return int(jobs)
    try:
        return max(1, sum(ex.client.nthreads().values()))
    except Exception:   # noqa: BLE001 - an estimate: one worker errs long
        return 1


def _weigh_sweep(args, grid, ex) -> None:
    """Refuse a grid estimated beyond ``budget.LIMIT_HOURS`` unless ``--long``, as ``run``
    refuses a run (``budget.sweep``: counted and probed, not planned)."""
    from .run import weigh

    n = _workers(ex)
    cost = budget.sweep(grid, workers=n)
    weigh(args, cost, what=f"{args.grid}: this sweep of {grid.size} runs on {n} worker"
           f"{'' if n == 1 else 's'}", fewer="fewer runs or bands",
           keeps="the store keeps every finished run")


def add_sweep(sub, common) -> None:
    w = sub.add_parser("sweep", parents=[common], help="run a TOML grid into the result store",
                       description="Run every point of a sweep grid that the store does not "
                                   "hold yet; each finished run is stored at once.")
    w.add_argument("grid", metavar="GRID.toml", help="sweep grid ([sweep] table)")
    w.add_argument("--store", metavar="PATH",
                   help="SQLite store (default: the grid's store, else results/<grid>.sqlite)")
    x = w.add_mutually_exclusive_group()
    x.add_argument("--jobs", "-j", type=int_at_least(1), metavar="N",
                   help="local worker processes (default: one per CPU)")
    x.add_argument("--scheduler", metavar="ADDRESS", type=_scheduler,
                   help="Dask scheduler, e.g. tcp://host:8786 (tcp, tls, ws or wss; needs the "
                        "dask extra); connecting may take SHEARZONE_SCHEDULER_TIMEOUT "
                        "seconds (default 20)")
    w.add_argument("--dry-run", action="store_true", help="list the runs, run nothing")
    w.add_argument("--long", action="store_true",
                   help="run even if the grid is estimated to take more than "
                        f"{budget.LIMIT_HOURS:g} h (the estimate is printed before a grid "
                        f"of more than {budget.SAY_SECONDS:g} s)")
    w.add_argument("--reuse-other-engine-releases", action="store_true",
                   help="keep a stored run that another release of its (plugin) engine made "
                        "(default: run it again and replace it)")
    w.set_defaults(func=cmd_sweep)
