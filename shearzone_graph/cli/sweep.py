"""``shearzone sweep``: every point of a TOML grid that the store does not hold yet."""

from __future__ import annotations

from pathlib import Path

from .kit import int_at_least, show_progress, writable_folder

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


def cmd_sweep(args) -> int:
    """``shearzone sweep GRID.toml``: 1 if a run failed, else 0."""
    from ..config import sweep_grid
    from ..store import ResultStore
    from ..sweep import make_executor, plan_sweep, run_sweep

    grid_file = Path(args.grid)
    grid = sweep_grid(grid_file)
    specs = plan_sweep(grid)
    store_path = _store_path(args, grid, grid_file)
    if args.dry_run:
        stored = set()
        if store_path.exists():
            with ResultStore(store_path, create=False, readonly=True) as st:
                stored = st.keys()
        for s in specs:
            print(f"{'stored ' if s.key in stored else 'to run '} {s.describe()}")
        n = sum(s.key in stored for s in specs)
        print(f"{len(specs)} runs planned: {n} stored, {len(specs) - n} to run; "
              f"store {store_path}")
        return 0
    writable_folder(store_path.parent if str(store_path.parent) else Path("."), "--store")
    # Connect first: an unreachable scheduler must not leave a new, empty store behind.
    with make_executor(jobs=args.jobs, scheduler=args.scheduler) as ex:
        with ResultStore(store_path) as store:
            if args.verbosity >= 0:
                n = len(store.keys() & {s.key for s in specs})
                print(f"sweep {grid_file}: {len(specs)} runs planned, {n} stored, "
                      f"{len(specs) - n} to run on {ex.describe()}", flush=True)
            rep = run_sweep(specs, store, ex, progress=show_progress(args),
                            source=str(grid_file))
            total = len(store)
    if args.verbosity >= 0:
        print(f"done {rep.done}, skipped {rep.skipped}, failed {len(rep.failed)} in "
              f"{rep.seconds:.1f} s; store {store_path} holds {total} runs")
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
    x.add_argument("--scheduler", metavar="ADDRESS", type=_scheduler,
                   help="Dask scheduler, e.g. tcp://host:8786 (tcp, tls, ws or wss; needs the "
                        "dask extra); connecting may take SHEARZONE_SCHEDULER_TIMEOUT "
                        "seconds (default 20)")
    w.add_argument("--dry-run", action="store_true", help="list the runs, run nothing")
    w.set_defaults(func=cmd_sweep)
