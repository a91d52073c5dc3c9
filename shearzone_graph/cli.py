"""The ``shearzone`` command.

Subcommands: ``run`` (one scene: summary, JSON, CSV profiles, figure),
``sweep`` (a TOML grid into the result store, on a process pool or a Dask
cluster), ``export`` (the store as CSV or Parquet), ``continuum`` (the
alpha = 1 Unger curves), ``validate`` (the paper's figures, from a checkout)
and ``bench`` (the engine benchmarks).

Bad input (a scene value out of range, an unknown engine or variant, a
malformed TOML file, an output folder that cannot be written) is reported in
one line naming the field and the value, with exit status 2, before anything
is computed or written. See ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import logging
import os
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["main", "build_parser", "DEFAULT_SCENE", "InputError"]

log = logging.getLogger("shearzone_graph.cli")

# The scene `shearzone run` runs with no arguments: an open zone (H/R_s = 0.5)
# at the paper's best-matching disorder, a few seconds on one core with scipy.
DEFAULT_SCENE = {"split_radius": 60, "disorder": 0.5, "bands": 3000}
DEFAULT_HEIGHT_RATIO = 0.5  # H = round(0.5 R_s) unless H is given


class InputError(ValueError):
    """Bad input found by the CLI itself (an output path, a flag combination)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2, no usage block
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


# --- helpers ------------------------------------------------------------------------------
def _setup_logging(level: int) -> None:
    levels = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}
    logging.basicConfig(level=levels.get(max(-1, min(level, 2)), logging.DEBUG),
                        format="shearzone: %(message)s", stream=sys.stderr, force=True)


def _show_progress(args) -> bool:
    return sys.stderr.isatty() and args.verbosity >= 0


def _writable_folder(path, flag: str, create: bool = True) -> Path:
    """Make sure ``path`` is (or can become) a writable folder, or raise naming ``flag``."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{flag}: {str(p)!r} exists and is not a folder")
    if not p.exists():
        if not create:
            raise InputError(f"{flag}: folder {str(p)!r} does not exist")
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{flag}: cannot create folder {str(p)!r}: "
                             f"{exc.strerror or exc}") from None
    try:
        with tempfile.TemporaryFile(dir=p):
            pass
    except OSError as exc:
        raise InputError(f"{flag}: folder {str(p)!r} is not writable: "
                         f"{exc.strerror or exc}") from None
    return p


def _writable_file(path, flag: str) -> Path:
    p = Path(path)
    if p.exists() and p.is_dir():
        raise InputError(f"{flag}: {str(p)!r} is a folder, not a file")
    _writable_folder(p.parent if str(p.parent) else Path("."), flag)
    return p


def _atomic_write(path: Path, data) -> None:
    from .persist import atomic_write

    atomic_write(path, data)


def _csv_text(header, rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def _num(v) -> str:
    return "" if v is None or v != v else repr(float(v))


def _pm(value, err, digits=2) -> str:
    import math

    if value is None or not math.isfinite(value):
        return "-"
    if err is None or not math.isfinite(err):
        return f"{value:.{digits}f}"
    return f"{value:.{digits}f} +- {err:.{digits}f}"


# --- run ----------------------------------------------------------------------------------
NUMBER_KEYS = ("R_c", "R_c_err", "W", "W_err", "h_top", "h_top_err", "W_c", "W_c_err", "m",
               "m_err")


def _numbers(res, cfg) -> dict:
    """The ``--json`` document: the headline numbers beside the scene (lattice units)."""
    from .persist import json_value as _jsonable

    s = res.summary()
    d = {"scene": res.scene.to_dict()}
    d.update({k: s[k] for k in NUMBER_KEYS})
    d.update({"surface_status": s["surface_status"], "axis_status": s["axis_status"],
              "bands": res.bands, "burn_in": res.burn_in, "stationary": res.stationary,
              "engine": res.engine, "seed": res.seed, "version": res.version})
    return _jsonable(d)


def format_summary(res, wall: float) -> str:
    sc = res.scene
    s = res.summary()
    lines = [
        f"scene    R_s = {sc.split_radius}, H = {sc.fill_height} (H/R_s = "
        f"{sc.fill_height / sc.split_radius:.3g}), alpha = {sc.disorder:g}; {sc.paths} paths, "
        f"stencil {sc.stencil}, {sc.cost_rule} cost, refresh {sc.refresh}",
        f"surface  R_c = {_pm(s['R_c'], s['R_c_err'])}   W = {_pm(s['W'], s['W_err'])}   "
        f"[{s['surface_status']}]",
        f"axis     h_top = {_pm(s['h_top'], s['h_top_err'])}   W_c = "
        f"{_pm(s['W_c'], s['W_c_err'])}   [{s['axis_status']}]",
        f"order    m = {_pm(s['m'], s['m_err'], 3)} (fraction of open bands)",
        f"run      {res.bands} bands, burn-in {res.burn_in} "
        f"({'stationary' if res.stationary else 'NOT stationary'}), "
        f"{s['bands_per_second']:.0f} bands/s, {wall:.1f} s; engine {res.engine}, "
        f"seed {res.seed['entropy']}",
    ]
    return "\n".join(lines)


def _write_run_outputs(out: Path, res, cfg, wall: float, figure: bool) -> list[Path]:
    """result.json, the CSV tables and figure.png, each written atomically."""
    import numpy as np

    from .persist import json_value as _jsonable

    written = []
    doc = {"config": cfg.to_dict(), "wall_seconds": wall}
    doc.update(res.to_dict())
    p = out / "result.json"
    _atomic_write(p, json.dumps(_jsonable(doc), indent=1, allow_nan=False) + "\n")
    written.append(p)
    if res.omega is not None:
        occ = res.occurrence if res.occurrence is not None else np.full(res.omega.shape, np.nan)
        n_r, n_h = res.omega.shape
        rows = [(r, _num(res.omega[r, -1]), _num(occ[r, -1])) for r in range(n_r)]
        p = out / "surface_profile.csv"
        _atomic_write(p, _csv_text(("r", "omega", "occurrence"), rows))
        written.append(p)
        rows = [(h, _num(res.omega[0, h]), _num(occ[0, h])) for h in range(n_h)]
        p = out / "axis_profile.csv"
        _atomic_write(p, _csv_text(("h", "omega", "occurrence"), rows))
        written.append(p)
        rows = [(r, h, _num(res.omega[r, h]), _num(occ[r, h]))
                for r in range(n_r) for h in range(n_h)]
        p = out / "field.csv"
        _atomic_write(p, _csv_text(("r", "h", "omega", "occurrence"), rows))
        written.append(p)
    if res.costs is not None and res.ends_r is not None:
        rows = [(i, _num(res.costs[i]), int(res.ends_r[i]), int(res.ends_h[i]),
                 int(res.ends_r[i] > 0), _num(res.mean_xi[i]), int(i >= res.burn_in))
                for i in range(len(res.costs))]
        p = out / "bands.csv"
        _atomic_write(p, _csv_text(("band", "cost", "end_r", "end_h", "open", "mean_xi",
                                    "retained"), rows))
        written.append(p)
    if figure:
        from .plotting import run_figure

        buf = io.BytesIO()
        run_figure(res).savefig(buf, dpi=120, format="png")
        p = out / "figure.png"
        _atomic_write(p, buf.getvalue())
        written.append(p)
    return written


def cmd_run(args) -> int:
    from .config import run_config
    from .dynamics import Simulation

    flags = {"split_radius": args.split_radius, "fill_height": args.fill_height,
             "disorder": args.disorder, "stencil": args.stencil, "paths": args.paths,
             "cost_rule": args.cost_rule, "refresh": args.refresh, "margin": args.margin,
             "outer_radius": args.outer_radius, "bands": args.bands, "seed": args.seed,
             "engine": args.engine}
    cfg = run_config(args.config, flags, defaults=DEFAULT_SCENE,
                     default_height_ratio=DEFAULT_HEIGHT_RATIO)
    json_path = _writable_file(args.json, "--json") if args.json else None
    ckpt = _writable_file(args.checkpoint, "--checkpoint") if args.checkpoint else None
    out = _writable_folder(args.out, "--out")
    sim = None
    if ckpt is not None and ckpt.exists():
        try:
            sim = Simulation.load(str(ckpt), engine=cfg.engine)
        except ValueError as exc:
            raise InputError(f"--checkpoint: {exc}") from None
        if sim.scene != cfg.scene or sim.seedseq.entropy != cfg.seed:
            raise InputError(f"--checkpoint: {str(ckpt)!r} holds another run "
                             f"(scene {sim.scene.to_dict()}, seed {sim.seedseq.entropy})")
        log.info("resuming %s at band %d", ckpt, sim.n)
    else:
        sim = Simulation(cfg.scene, engine=cfg.engine, seed=cfg.seed)
    log.info("running %s bands on %s", cfg.bands, cfg.engine)
    t0 = time.perf_counter()
    sim.run_to(cfg.bands, progress=_show_progress(args),
               checkpoint=str(ckpt) if ckpt else None)
    res = sim.result()
    wall = time.perf_counter() - t0
    written = _write_run_outputs(out, res, cfg, wall, figure=not args.no_figure)
    if json_path is not None:
        _atomic_write(json_path, json.dumps(_numbers(res, cfg), indent=1, allow_nan=False)
                      + "\n")
        written.append(json_path)
    if args.verbosity >= 0:
        print(format_summary(res, wall))
        for note in res.notes:
            print(f"note     {note}")
        print(f"wrote    {', '.join(str(p) for p in written)}")
    return 0


# --- sweep --------------------------------------------------------------------------------
def _store_path(args, grid, grid_file: Path) -> Path:
    if args.store:
        return Path(args.store)
    if grid.store:
        p = Path(grid.store)
        return p if p.is_absolute() else grid_file.parent / p
    return Path("results") / f"{grid_file.stem}.sqlite"


def cmd_sweep(args) -> int:
    from .config import sweep_grid
    from .store import ResultStore
    from .sweep import make_executor, plan_sweep, run_sweep

    if args.jobs is not None and args.jobs < 1:
        raise InputError(f"--jobs must be >= 1, got {args.jobs}")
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
    _writable_folder(store_path.parent if str(store_path.parent) else Path("."), "--store")
    # Connect first: an unreachable scheduler must not leave a new, empty store behind.
    with make_executor(jobs=args.jobs, scheduler=args.scheduler) as ex:
        with ResultStore(store_path) as store:
            if args.verbosity >= 0:
                n = len(store.keys() & {s.key for s in specs})
                print(f"sweep {grid_file}: {len(specs)} runs planned, {n} stored, "
                      f"{len(specs) - n} to run on {ex.describe()}", flush=True)
            rep = run_sweep(specs, store, ex, progress=_show_progress(args),
                            source=str(grid_file))
            total = len(store)
    if args.verbosity >= 0:
        print(f"done {rep.done}, skipped {rep.skipped}, failed {len(rep.failed)} in "
              f"{rep.seconds:.1f} s; store {store_path} holds {total} runs")
    return 1 if rep.failed else 0


# --- export -------------------------------------------------------------------------------
def cmd_export(args) -> int:
    from .store import ResultStore

    store_path = Path(args.store)
    if not store_path.exists():
        raise InputError(f"store: {str(store_path)!r} does not exist")
    fmt = args.format
    if fmt is None:
        fmt = "parquet" if args.out and Path(args.out).suffix in (".parquet", ".pq") else "csv"
    if fmt == "parquet":
        if not args.out:
            raise InputError("--format parquet needs --out PATH")
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InputError("--format parquet needs pyarrow (pip install pyarrow); "
                             "use --format csv") from None
    out = _writable_file(args.out, "--out") if args.out else None
    with ResultStore(store_path, create=False, readonly=True) as st:
        df = st.table()
    if out is None:
        df.to_csv(sys.stdout, index=False)
        return 0
    buf = io.BytesIO()
    if fmt == "parquet":
        df.to_parquet(buf, index=False)
    else:
        buf.write(df.to_csv(index=False).encode())
    _atomic_write(out, buf.getvalue())
    if args.verbosity >= 0:
        print(f"wrote {len(df)} runs x {len(df.columns)} columns to {out} ({fmt})")
    return 0


# --- continuum, bench ---------------------------------------------------------------------
def cmd_continuum(args) -> int:
    from . import continuum

    # Check the output path before the solver spends seconds on the curves.
    rest = list(args.rest)
    for i, a in enumerate(rest):
        if a == "--out" and i + 1 < len(rest):
            _writable_file(rest[i + 1], "--out")
        elif a.startswith("--out="):
            _writable_file(a.split("=", 1)[1], "--out")
    try:
        return int(continuum.main(args.rest) or 0)
    except OSError as exc:
        where = f" {exc.filename!r}" if exc.filename else ""
        raise InputError(f"--out: cannot write{where}: {exc.strerror or exc}") from None


def cmd_bench(args) -> int:
    import importlib

    try:
        bench = importlib.import_module("shearzone_graph.bench")
    except ModuleNotFoundError as exc:
        if exc.name != "shearzone_graph.bench":
            raise
        raise InputError("the benchmarks are not part of this installation (no module "
                         "shearzone_graph.bench); see benchmarks/ in the source tree") from None
    return int(bench.main(args.rest) or 0)


def cmd_validate(args) -> int:
    """``python -m validation`` of the source tree (the paper's figures and claims)."""
    import importlib

    root = Path(__file__).resolve().parents[1]
    if not (root / "validation" / "__main__.py").exists():
        raise InputError("the validation entries live in the source tree (validation/), which "
                         "this installation does not have; use a checkout with pip install -e .")
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    mod = importlib.import_module("validation.__main__")
    return int(mod.main(args.rest) or 0)


# --- parser -------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    from ._version import __version__

    common = _Parser(add_help=False)
    g = common.add_argument_group("messages")
    g.add_argument("-v", "--verbose", action="count", default=0,
                   help="more messages (-vv for debugging)")
    g.add_argument("-q", "--quiet", action="count", default=0,
                   help="only errors; no summary, no progress bar")

    p = _Parser(prog="shearzone",
                description="The lattice model of shear zones in split-bottom granular flow "
                            "(Torok, Unger, Kertesz, Wolf, PRE 75, 011305).")
    p.add_argument("--version", action="version", version=f"shearzone-graph {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    r = sub.add_parser("run", parents=[common], help="run one scene",
                       description="Run one scene, print its numbers, write result.json, CSV "
                                   "profiles and figure.png to --out. With no arguments: "
                                   "R_s = 60, H = 30, alpha = 0.5, 3000 bands.")
    r.add_argument("-c", "--config", metavar="TOML",
                   help="scene file with [scene] and [run] tables; flags override it")
    s = r.add_argument_group("scene (default: R_s = 60, H = round(R_s / 2), alpha = 0.5)")
    s.add_argument("--split-radius", type=int, metavar="R_S", help="R_s, lattice units (>= 1)")
    s.add_argument("--fill-height", type=int, metavar="H", help="H, lattice units (>= 1)")
    s.add_argument("--disorder", type=float, metavar="ALPHA",
                   help="alpha in [0, 1]; 1 = deterministic")
    s.add_argument("--stencil", type=int, metavar="{8,16}", help="moves (default 8)")
    s.add_argument("--paths", metavar="{free,directed}", help="path variant (default free)")
    s.add_argument("--cost-rule", metavar="{midpoint,arrival}",
                   help="arc weight rule (default midpoint)")
    s.add_argument("--refresh", metavar="{nn,path,nnn}", help="refresh rule (default nn)")
    s.add_argument("--margin", type=int, metavar="N", help="free paths: columns beyond R_s")
    s.add_argument("--outer-radius", type=int, metavar="R",
                   help="free paths: outer wall radius instead of a margin")
    g = r.add_argument_group("run")
    g.add_argument("--bands", type=int, metavar="N", help="bands in all, burn-in included "
                   f"(default {DEFAULT_SCENE['bands']})")
    g.add_argument("--seed", type=int, metavar="N", help="root seed (default 2007)")
    g.add_argument("--engine", metavar="NAME",
                   help="scipy (default), networkx, dag, incremental, dag-numba or auto")
    g.add_argument("--checkpoint", metavar="PATH",
                   help="checkpoint file: written during the run, continued if it exists")
    o = r.add_argument_group("files")
    o.add_argument("--out", default="out/run", metavar="DIR",
                   help="output folder (default out/run)")
    o.add_argument("--json", metavar="PATH", help="also write the headline numbers here")
    o.add_argument("--no-figure", action="store_true", help="skip figure.png")
    r.set_defaults(func=cmd_run)

    w = sub.add_parser("sweep", parents=[common], help="run a TOML grid into the result store",
                       description="Run every point of a sweep grid that the store does not "
                                   "hold yet; each finished run is stored at once.")
    w.add_argument("grid", metavar="GRID.toml", help="sweep grid ([sweep] table)")
    w.add_argument("--store", metavar="PATH",
                   help="SQLite store (default: the grid's store, else results/<grid>.sqlite)")
    x = w.add_mutually_exclusive_group()
    x.add_argument("--jobs", "-j", type=int, metavar="N",
                   help="local worker processes (default: one per CPU)")
    x.add_argument("--scheduler", metavar="ADDRESS",
                   help="Dask scheduler, e.g. tcp://host:8786 (needs the dask extra)")
    w.add_argument("--dry-run", action="store_true", help="list the runs, run nothing")
    w.set_defaults(func=cmd_sweep)

    e = sub.add_parser("export", parents=[common], help="the store as a CSV or Parquet table",
                       description="One row per stored run: scene, inputs, numbers.")
    e.add_argument("store", metavar="STORE", help="SQLite store")
    e.add_argument("--out", "-o", metavar="PATH", help="file to write (default: CSV on stdout)")
    e.add_argument("--format", metavar="{csv,parquet}", choices=("csv", "parquet"),
                   help="default: from the --out suffix (.parquet/.pq), else csv")
    e.set_defaults(func=cmd_export)

    sub.add_parser("continuum", add_help=False, help="the alpha = 1 Unger-model curves (CSV)",
                   description="Passes its arguments to the continuum solver: "
                               "--out CSV [--min --max --num].")

    sub.add_parser("validate", add_help=False,
                   help="the paper's figures and claims (validation/ of a checkout)",
                   description="Passes its arguments to python -m validation: "
                               "list | run [NAME ...] [--form quick|full] [--out DIR].")
    sub.add_parser("bench", add_help=False, help="engine benchmarks (shearzone bench --help)",
                   description="Passes its arguments to shearzone_graph.bench.")
    return p


_PASSTHROUGH = {"continuum": cmd_continuum, "bench": cmd_bench, "validate": cmd_validate}


def main(argv=None) -> int:
    """Entry point of the ``shearzone`` console script; returns the exit status."""
    from .config import ConfigError
    from .store import StoreError
    from .sweep import ExecutorError

    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    if argv and argv[0] in _PASSTHROUGH:
        # argparse's REMAINDER does not take leading options in a subparser:
        # hand everything after the command to the tool that owns it.
        args = argparse.Namespace(command=argv[0], rest=argv[1:], func=_PASSTHROUGH[argv[0]],
                                  verbose=0, quiet=0)
    else:
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # argparse: --help, --version, or a usage error (status 2)
            return int(exc.code or 0)
    if not getattr(args, "func", None):
        parser.print_help(sys.stderr)
        return 2
    args.verbosity = args.verbose - args.quiet
    _setup_logging(args.verbosity)
    # SIGTERM (a batch system's kill, `kill PID`) unwinds like Ctrl-C: workers are
    # stopped and the store is closed; runs already committed stay committed.
    import signal

    def _terminated(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    try:
        signal.signal(signal.SIGTERM, _terminated)
    except ValueError:  # not the main thread (embedded use): leave the handler alone
        pass
    try:
        return args.func(args)
    except (InputError, ConfigError, StoreError, ExecutorError) as exc:
        print(f"shearzone {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"shearzone {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `shearzone export s.sqlite | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
