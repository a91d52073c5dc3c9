"""``shearzone sweep``: every point of a TOML grid that the store does not hold yet."""

from __future__ import annotations

from pathlib import Path

from .kit import int_at_least, show_progress, writable_folder

__all__ = ["add_sweep", "cmd_sweep"]


def _store_path(args, grid, grid_file: Path) -> Path:
    if args.store:
        return Path(args.store)
    if grid.store:
        p = Path(grid.store)
        return p if p.is_absolute() else grid_file.parent / p
    return Path("results") / f"{grid_file.stem}.sqlite"


def cmd_sweep(args) -> int:
    """``shearzone sweep GRID.toml``: 1 if a run failed, else 0."""
    from ..config import sweep_grid
    from ..store import ResultStore
    from ..sweep import SweepPlan, make_executor, plan_against, plan_sweep, run_sweep

    grid_file = Path(args.grid)
    grid = sweep_grid(grid_file)
    specs = plan_sweep(grid)
    store_path = _store_path(args, grid, grid_file)
    reuse = args.reuse_other_engine_releases
    if args.dry_run:
        plan = SweepPlan(todo=list(specs), reuse=reuse)
        if store_path.exists():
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
        return 0
    writable_folder(store_path.parent if str(store_path.parent) else Path("."), "--store")
    # Connect first: an unreachable scheduler must not leave a new, empty store behind.
    with make_executor(jobs=args.jobs, scheduler=args.scheduler) as ex:
        with ResultStore(store_path) as store:
            if args.verbosity >= 0:
                plan = plan_against(specs, store, reuse=reuse)
                n = len(specs) - len(plan.todo)
                print(f"sweep {grid_file}: {len(specs)} runs planned, {n} stored, "
                      + (f"{plan.describe_other()}, " if plan.other_release else "")
                      + f"{len(plan.todo)} to run on {ex.describe()}", flush=True)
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
    x.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler, e.g. tcp://host:8786 (needs the dask extra)")
    w.add_argument("--dry-run", action="store_true", help="list the runs, run nothing")
    w.add_argument("--reuse-other-engine-releases", action="store_true",
                   help="keep a stored run that another release of its (plugin) engine made "
                        "(default: run it again and replace it)")
    w.set_defaults(func=cmd_sweep)
