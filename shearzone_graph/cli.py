"""The ``shearzone`` command: one parser, one subcommand per tool.

Subcommands: ``run`` (one scene: summary, JSON, CSV profiles, figure),
``sweep`` (a TOML grid into the result store, on a process pool or a Dask
cluster), ``export`` (the store as CSV or Parquet), ``continuum`` (the
alpha = 1 Unger curves), ``conformance`` (the corpus of cases for engines written
elsewhere, and its checker), ``validate`` (the paper's figures, ``python -m
validation`` of a checkout) and ``bench`` (the engine benchmarks, ``python -m
benchmarks`` of a checkout).

Bad input (a value out of range, an unknown engine or variant, a malformed
TOML file, an output folder that cannot be written) is reported in one line
naming the field and the value, with exit status 2, before anything is
computed or written. An interrupt (Ctrl-C, SIGTERM) at any moment, start-up
included, ends with one line and exit status 128 + the signal number (130
for Ctrl-C). See ``docs/cli.md``.

Adding a subcommand: write ``_add_NAME(sub, common)``, which calls
``sub.add_parser("NAME", parents=[common], ...)`` and sets ``func=`` to a
``cmd_NAME(args) -> int``, and list it in :data:`_COMMANDS`. Errors raised as
:class:`InputError` (or any error type in :func:`_user_errors`) become the
one-line exit-2 message.

The tools that live outside the package (``validation/``, ``benchmarks/``)
build their parsers with :class:`Parser` and :func:`tool_prog`, and run their
``main`` through :func:`guarded`, so they report errors and interrupts the
same way when ``shearzone validate``/``shearzone bench`` runs them.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import logging
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, Sequence

from . import budget
from ._signals import held

__all__ = ["main", "build_parser", "DEFAULT_SCENE", "InputError", "Parser", "tool_prog",
           "guarded", "int_at_least", "float_between", "writable_folder", "writable_file",
           "PROG_ENV", "READY_ENV"]

log = logging.getLogger("shearzone_graph.cli")

# The scene `shearzone run` runs with no arguments: an open zone (H/R_s = 0.5)
# at the paper's best-matching disorder, a few seconds on one core with scipy.
DEFAULT_SCENE = {"split_radius": 60, "disorder": 0.5, "bands": 3000}
DEFAULT_HEIGHT_RATIO = 0.5  # H = round(0.5 R_s) unless H is given

#: Environment variable giving a tool run by ``shearzone validate``/``bench`` its program name.
PROG_ENV = "SHEARZONE_PROG"
#: Environment variable naming a file the command creates once it handles interrupts
#: (so a supervisor, or a test, knows when a signal gets the one-line answer).
READY_ENV = "SHEARZONE_READY_FILE"


class InputError(ValueError):
    """Bad input found by the CLI itself (an output path, a flag combination)."""


class _Interrupted(KeyboardInterrupt):
    """SIGTERM (or another terminating signal) turned into an unwinding exception."""

    def __init__(self, signum: int):
        super().__init__(f"signal {signum}")
        self.signum = signum


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line with exit status 2."""

    def error(self, message):  # one line, exit status 2, no usage block
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def tool_prog(default: str) -> str:
    """The program name for a tool's parser: ``$SHEARZONE_PROG`` if set, else ``default``.

    ``shearzone validate`` sets it to ``"shearzone validate"`` when it runs
    ``python -m validation``, so usage lines say what the user typed.
    """
    return os.environ.get(PROG_ENV) or default


# --- argument types: a bad value is a one-line usage error naming the flag ----------------
def int_at_least(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type=``: an integer in ``[lo, hi]`` (``hi`` None: no upper limit).

    Examples
    --------
    >>> int_at_least(1)("3")
    3
    """
    def conv(text: str) -> int:
        try:
            v = int(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            want = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"must be {want}, got {v}")
        return v

    conv.__name__ = "integer"
    return conv


def float_between(lo: float, hi: float) -> Callable[[str], float]:
    """An argparse ``type=``: a finite number in ``[lo, hi]``.

    Examples
    --------
    >>> float_between(0, 1)("0.5")
    0.5
    """
    def conv(text: str) -> float:
        try:
            v = float(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(v) or not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo:g}, {hi:g}], got {text}")
        return v

    conv.__name__ = "number"
    return conv


# --- helpers ------------------------------------------------------------------------------
def _setup_logging(level: int) -> None:
    levels = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}
    logging.basicConfig(level=levels.get(max(-1, min(level, 2)), logging.DEBUG),
                        format="shearzone: %(message)s", stream=sys.stderr, force=True)


def _show_progress(args) -> bool:
    return sys.stderr.isatty() and args.verbosity >= 0


def writable_folder(path, flag: str, create: bool = True) -> Path:
    """Make sure ``path`` is (or can become) a writable folder, or raise naming ``flag``.

    Parameters
    ----------
    path : str or Path
    flag : str
        The option the path came from, named in the error.
    create : bool
        Create a missing folder (and its parents); else a missing folder is an error.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        The path is a file, cannot be created, or is not writable.
    """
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


#: What :func:`file_kind` calls each kind of file, for messages.
FILE_KINDS = {"empty": "an empty file", "sqlite": "an SQLite database (a result store?)",
              "zip": "a zip or .npz archive (a checkpoint?)", "png": "a PNG image",
              "parquet": "a Parquet table", "json": "a JSON document", "text": "a text file",
              "binary": "a binary file"}


def file_kind(path) -> str:
    """What an existing regular file is, from its first bytes: a key of :data:`FILE_KINDS`."""
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if not head:
        return "empty"
    for magic, kind in ((b"SQLite format 3\x00", "sqlite"), (b"PK\x03\x04", "zip"),
                        (b"\x89PNG\r\n\x1a\n", "png"), (b"PAR1", "parquet")):
        if head.startswith(magic):
            return kind
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 4:      # not merely a character cut at the 4096th byte
            return "binary"
        text = head[:exc.start].decode("utf-8")
    if "\x00" in text:
        return "binary"
    return "json" if text.lstrip().startswith(("{", "[")) else "text"


def _same_path(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.abspath(a) == os.path.abspath(b)


def writable_file(path, flag: str, suffixes: Sequence[str] | None = None,
                  replaces: Sequence[str] | None = None,
                  others: dict | None = None) -> Path:
    """Make sure a file can be written at ``path`` (its folder is created if missing).

    Parameters
    ----------
    path : str or Path
    flag : str
        The option the path came from, named in the error.
    suffixes : sequence of str, optional
        Accepted file name endings (``".csv"``); anything else is refused.
    replaces : sequence of str, optional
        The kinds of existing file (:func:`file_kind`) the command may write over, e.g.
        ``("json",)``; an existing file of another kind is refused and left as it is.
        ``None``: any regular file.
    others : dict, optional
        ``{description: path}`` of the command's other inputs and outputs; ``path`` may be
        none of them (``--json`` pointed at the run's own ``result.json``).

    Returns
    -------
    Path

    Raises
    ------
    InputError
    """
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise InputError(f"{flag}: cannot write {p.suffix or 'a file without a suffix'!s} "
                         f"({str(p)!r}); use {' or '.join(suffixes)}")
    if p.exists() and p.is_dir():
        raise InputError(f"{flag}: {str(p)!r} is a folder, not a file")
    if p.exists() and not p.is_file():
        # a device or a fifo: the atomic rename would replace the node itself (/dev/null)
        raise InputError(f"{flag}: {str(p)!r} is not a regular file (a device or a pipe); "
                         "give a file name")
    for what, q in (others or {}).items():
        if q is not None and _same_path(p, Path(q)):
            raise InputError(f"{flag}: {str(p)!r} is also {what}; give another path")
    if replaces is not None and p.is_file():
        try:
            kind = file_kind(p)
        except OSError as exc:
            raise InputError(f"{flag}: cannot read {str(p)!r}: {exc.strerror or exc}") from None
        if kind != "empty" and kind not in replaces:
            want = " or ".join(FILE_KINDS[k].split(" (")[0] for k in replaces)
            raise InputError(f"{flag}: {str(p)!r} exists and is {FILE_KINDS[kind]}, not "
                             f"{want}; it is left as it is: give another path")
    writable_folder(p.parent if str(p.parent) else Path("."), flag)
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
              "error_too_short": bool(s["error_too_short"]),
              "bands": res.bands, "burn_in": res.burn_in, "stationary": res.stationary,
              "engine": res.engine, "seed": res.seed, "version": res.version})
    return _jsonable(d)


def _zone(name_pos, name_w, fit) -> str:
    """One zone's numbers; a fit withheld as impossible says why."""
    reason = getattr(fit, "reason", "")
    return (f"{name_pos} = {_pm(fit.position, fit.position_err)}   "
            f"{name_w} = {_pm(fit.width, fit.width_err)}   [{fit.status}"
            + (f": {reason}]" if reason else "]"))


def format_summary(res, wall: float) -> str:
    """The lines ``shearzone run`` prints: scene, surface zone, axis zone, order, run."""
    sc = res.scene
    s = res.summary()
    lines = [
        f"scene    {sc.describe()}",
        f"surface  {_zone('R_c', 'W', res.surface)}",
        f"axis     {_zone('h_top', 'W_c', res.axis)}",
        f"order    m = {_pm(s['m'], s['m_err'], 3)} (fraction of open bands)",
        f"run      {res.bands} bands, burn-in {res.burn_in} "
        f"({'stationary' if res.stationary else 'NOT stationary'}), "
        + (f"errors NOT bounded (too short: about {res.bands_needed} bands would do), "
           if getattr(res, "error_too_short", False) else "") +
        f"{s['bands_per_second']:.0f} bands/s, {wall:.1f} s; engine {res.engine}, "
        f"seed {res.seed['entropy']}",
    ]
    return "\n".join(lines)


#: The files ``shearzone run`` writes into ``--out`` (and into each ``replica_i``).
RUN_FILES = ("result.json", "surface_profile.csv", "axis_profile.csv", "field.csv", "bands.csv",
             "figure.png")


def _run_outputs(out: Path, replicas: int) -> dict:
    """``{description: path}`` of every file ``shearzone run --out OUT`` writes."""
    outs = {f"the run's {name} (--out)": out / name for name in RUN_FILES}
    if replicas > 1:
        for i in range(replicas):
            outs.update({f"replica {i}'s {name} (--out)": out / f"replica_{i}" / name
                         for name in RUN_FILES})
    return outs


def _write_run_outputs(out: Path, res, cfg, wall: float, figure: bool,
                       replica=None) -> list[Path]:
    """result.json, the CSV tables and figure.png, each written atomically (``replica``:
    ``(i, n)`` for replica ``i`` of ``n``, named in the figure's title)."""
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
        run_figure(res, replica=replica).savefig(buf, dpi=120, format="png")
        p = out / "figure.png"
        _atomic_write(p, buf.getvalue())
        written.append(p)
    return written


def cmd_run(args) -> int:
    from .config import run_config
    from .dynamics import Simulation

    from .scene import scene_arguments

    flags = scene_arguments(args)
    flags.update({"bands": args.bands, "seed": args.seed, "engine": args.engine})
    cfg = run_config(args.config, flags, defaults=DEFAULT_SCENE,
                     default_height_ratio=DEFAULT_HEIGHT_RATIO)
    replicas = args.replicas if args.replicas is not None else (1 if args.checkpoint else
                                                                 DEFAULT_REPLICAS)
    if replicas > 1 and args.checkpoint:
        raise InputError("--checkpoint: a checkpoint holds one run; use it with --replicas 1")
    if replicas > 1 and cfg.bands // replicas < 2:
        raise InputError(f"--bands: {cfg.bands} bands cannot be split into {replicas} replicas "
                         "of at least 2 bands; give more bands or fewer --replicas")
    outputs = _run_outputs(Path(args.out), replicas)
    json_path = writable_file(args.json, "--json", replaces=("json",),
                              others={**outputs, "the --checkpoint": args.checkpoint}
                              ) if args.json else None
    ckpt = writable_file(args.checkpoint, "--checkpoint", replaces=("zip",),
                         others=outputs) if args.checkpoint else None
    made_out = not Path(args.out).exists()
    out = writable_folder(args.out, "--out")
    if replicas > 1:
        return _run_replicas(args, cfg, replicas, out, made_out, json_path)
    try:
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
            sim = Simulation(cfg.scene, engine=cfg.engine, rng=cfg.seed)
        t0 = time.perf_counter()
        if not sim.deterministic:
            _weigh(args, budget.probe(sim, max(cfg.bands - sim.n, 0)))
        log.info("running %s bands on %s", cfg.bands, cfg.engine)
        try:
            sim.run_to(cfg.bands, progress=_show_progress(args),
                       checkpoint=str(ckpt) if ckpt else None)
        except KeyboardInterrupt as exc:
            if ckpt is not None and ckpt.exists():
                exc.shearzone_note = (f"checkpoint {str(ckpt)!r} holds {sim.n} "
                                      f"band{'' if sim.n == 1 else 's'}; the same command "
                                      "continues from there")
            raise
    except BaseException:
        # nothing half-made: an output folder this run created and left empty goes again
        if made_out and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
        raise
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


DEFAULT_REPLICAS = 4


def _engine_help() -> str:
    """``--engine``'s help: the package's engines, those installed distributions declare
    (entry points, read without importing the engines), and ``auto``."""
    from importlib.metadata import entry_points

    plugins = sorted({ep.name for ep in entry_points(group="shearzone_graph.engines")}
                     - {"scipy", "networkx", "dag", "incremental", "dag-numba", "auto"})
    return ("scipy (default), networkx, dag, incremental, dag-numba, "
            + "".join(f"{p}, " for p in plugins) + "or auto")


class _LazySimulation:
    """A :class:`~shearzone_graph.Simulation` built on first use (a probe of a certainly short
    run never builds one); ``scene`` and ``engine`` are there without building."""

    def __init__(self, make, scene, engine: str):
        import types

        self._make, self._sim = make, None
        self.scene, self.engine = scene, types.SimpleNamespace(name=engine)

    def __getattr__(self, name):
        if self._sim is None:
            self._sim = self._make()
        return getattr(self._sim, name)

    def step(self):
        """One band of the probe's run (built on the first)."""
        return self.__getattr__("step")()


def _weigh(args, cost) -> None:
    """Refuse a run estimated beyond ``budget.LIMIT_HOURS`` unless ``--long``; say the
    estimate of one beyond ``budget.SAY_SECONDS``."""
    if not cost.measured:
        return
    if cost.seconds > budget.LIMIT_HOURS * 3600 and not args.long:
        raise InputError(f"--bands: this run would take {cost.describe()}, more than "
                         f"{budget.LIMIT_HOURS:g} h; ask for fewer bands, or pass --long to run "
                         "it anyway (with --checkpoint an interrupted run loses nothing)")
    if cost.seconds > budget.SAY_SECONDS and args.verbosity >= 0:
        print(f"estimate {cost.describe()}", file=sys.stderr, flush=True)


def _run_replicas(args, cfg, replicas: int, out: Path, made_out: bool, json_path) -> int:
    """``shearzone run`` with independent replicas: means and the replicas' spread.

    The ``--bands`` are split evenly among the replicas (each with its own burn-in);
    replica ``i`` runs from the ``i``-th spawned child of the seed and writes the usual
    files into ``OUT/replica_i``; ``OUT/result.json`` holds the combined numbers.
    """
    from .dynamics import run_replicas
    from .persist import json_value as _jsonable

    per = cfg.bands // replicas
    log.info("running %d replicas of %d bands on %s, %d jobs", replicas, per, cfg.engine,
             args.jobs)
    t0 = time.perf_counter()
    try:
        if cfg.scene.disorder < 1:
            from .dynamics import Simulation

            # a run like the replicas', timed and thrown away (it builds only when needed)
            probe = _LazySimulation(lambda: Simulation(cfg.scene, engine=cfg.engine,
                                                       rng=cfg.seed), cfg.scene, cfg.engine)
            _weigh(args, budget.probe(probe, per, runs=replicas, workers=args.jobs))
            del probe
        comb, results = run_replicas(cfg.scene, bands=per, replicas=replicas, engine=cfg.engine,
                                     rng=cfg.seed, jobs=args.jobs)
    except BaseException:
        if made_out and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
        raise
    wall = time.perf_counter() - t0
    written = []
    for i, res in enumerate(results):
        sub = out / f"replica_{i}"
        sub.mkdir(exist_ok=True)
        written += _write_run_outputs(sub, res, cfg, wall, figure=not args.no_figure and i == 0,
                                      replica=(i, replicas))
    if not args.no_figure:   # replica 0's figure, titled as such, also as OUT/figure.png
        p = out / "figure.png"
        _atomic_write(p, (out / "replica_0" / "figure.png").read_bytes())
        written.append(p)
    numbers = {"scene": cfg.scene.to_dict(), **{k: comb[k] for k in NUMBER_KEYS},
               "error": f"spread of {replicas} independent replicas (std / sqrt(n))",
               "replicas": replicas, "bands_per_replica": per,
               "bands": int(sum(r.bands for r in results)),
               "burn_in": [int(r.burn_in) for r in results],
               "stationary": all(r.stationary for r in results),
               "engine": results[0].engine, "seed": results[0].seed, "version": results[0].version}
    numbers.update({f"{k}_n": comb[f"{k}_n"] for k in ("R_c", "W", "h_top", "W_c", "m")})
    doc = {"config": cfg.to_dict(), "wall_seconds": wall, "combined": numbers,
           "replicas": [r.summary() for r in results]}
    p = out / "result.json"
    _atomic_write(p, json.dumps(_jsonable(doc), indent=1, allow_nan=False) + "\n")
    written.insert(0, p)
    if json_path is not None:
        _atomic_write(json_path, json.dumps(_jsonable(numbers), indent=1, allow_nan=False) + "\n")
        written.append(json_path)
    if args.verbosity >= 0:
        print(format_replicas(cfg.scene, comb, results, wall))
        for i, res in enumerate(results):
            # a replica's own jackknife is not what these errors are: no error_too_short
            for note in res.notes:
                if not note.startswith("error_too_short:"):
                    print(f"note     replica {i}: {note}")
        print(f"wrote    {out / 'result.json'}, {out}/replica_0..{replicas - 1}/"
              + (f", {json_path}" if json_path is not None else ""))
    return 0


def format_replicas(scene, comb: dict, results, wall: float) -> str:
    """The lines ``shearzone run --replicas N`` prints (errors: the replicas' spread)."""
    n = len(results)

    def fits(attr):
        got = [getattr(r, attr) for r in results]
        ok = sum(f.status == "ok" for f in got)
        bad = next((f for f in got if f.status != "ok"), None)
        why = "" if bad is None else f"; replica {got.index(bad)}: {bad.status}"
        return f"[{ok} of {n} replicas fit ok{why}]"

    burn = sorted(int(r.burn_in) for r in results)
    unst = sum(not r.stationary for r in results)
    return "\n".join([
        f"scene    {scene.describe()}",
        f"surface  R_c = {_pm(comb['R_c'], comb['R_c_err'])}   W = {_pm(comb['W'], comb['W_err'])}"
        f"   {fits('surface')}",
        f"axis     h_top = {_pm(comb['h_top'], comb['h_top_err'])}   W_c = "
        f"{_pm(comb['W_c'], comb['W_c_err'])}   {fits('axis')}",
        f"order    m = {_pm(comb['m'], comb['m_err'], 3)} (fraction of open bands)",
        f"run      {n} replicas x {results[0].bands} bands, burn-in {burn[0]}-{burn[-1]} "
        f"({'stationary' if not unst else f'{unst} NOT stationary'}), {wall:.1f} s; "
        f"engine {results[0].engine}, seed {results[0].seed['entropy']}",
        f"errors   +- is the spread of {n} independent replicas, std/sqrt({n}) (calibrated: "
        "docs/accuracy.md)",
    ])


def _add_run(sub, common) -> None:
    r = sub.add_parser("run", parents=[common], help="run one scene",
                       description="Run one scene, print its numbers, write result.json, CSV "
                                   "profiles and figure.png to --out. With no arguments: "
                                   "R_s = 60, H = 30, alpha = 0.5, 3000 bands.")
    r.add_argument("-c", "--config", metavar="TOML",
                   help="scene file with [scene] and [run] tables; flags override it")
    from .scene import add_scene_arguments

    add_scene_arguments(r.add_argument_group(
        "scene (default: R_s = 60, H = round(R_s / 2), alpha = 0.5)"))
    g = r.add_argument_group("run")
    g.add_argument("--bands", type=int, metavar="N", help="bands in all, burn-in included "
                   f"(default {DEFAULT_SCENE['bands']})")
    g.add_argument("--seed", type=int, metavar="N", help="root seed (default 2007)")
    g.add_argument("--engine", metavar="NAME", help=_engine_help())
    g.add_argument("--replicas", type=int_at_least(1), metavar="N",
                   help=f"independent replicas sharing --bands (default {DEFAULT_REPLICAS}; 1 "
                        "with --checkpoint); +- is their spread, a calibrated error. With 1, "
                        "+- is the run's block jackknife; a run too short to bound it says so "
                        "(error_too_short, docs/accuracy.md)")
    g.add_argument("--jobs", type=int_at_least(1), default=1, metavar="J",
                   help="worker processes for the replicas (default 1)")
    g.add_argument("--long", action="store_true",
                   help="run even if the run is estimated to take more than "
                        f"{budget.LIMIT_HOURS:g} h (the estimate is printed before a run "
                        f"of more than {budget.SAY_SECONDS:g} s)")
    g.add_argument("--checkpoint", metavar="PATH",
                   help="checkpoint file: written during the run, continued if it exists "
                        "(one run: --replicas 1)")
    o = r.add_argument_group("files")
    o.add_argument("--out", default="out/run", metavar="DIR",
                   help="output folder (default out/run)")
    o.add_argument("--json", metavar="PATH", help="also write the headline numbers here")
    o.add_argument("--no-figure", action="store_true", help="skip figure.png")
    r.set_defaults(func=cmd_run)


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
            rep = run_sweep(specs, store, ex, progress=_show_progress(args),
                            source=str(grid_file))
            total = len(store)
    if args.verbosity >= 0:
        print(f"done {rep.done}, skipped {rep.skipped}, failed {len(rep.failed)} in "
              f"{rep.seconds:.1f} s; store {store_path} holds {total} runs")
    return 1 if rep.failed else 0


def _add_sweep(sub, common) -> None:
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
    w.set_defaults(func=cmd_sweep)


# --- export -------------------------------------------------------------------------------
EXPORT_FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


def cmd_export(args) -> int:
    from .store import ResultStore

    store_path = Path(args.store)
    if not store_path.exists():
        raise InputError(f"store: {str(store_path)!r} does not exist")
    fmt = args.format
    out = None
    if args.out:
        suffix = Path(args.out).suffix.lower()
        if fmt is None:
            if suffix not in EXPORT_FORMATS:
                raise InputError(f"--out: cannot export to {suffix or 'a file without a suffix'}"
                                 f" ({args.out!r}); use .csv or .parquet")
            fmt = EXPORT_FORMATS[suffix]
        out = writable_file(args.out, "--out",
                            replaces=("parquet",) if fmt == "parquet" else ("text",),
                            others={"the store being exported": store_path})
    fmt = fmt or "csv"
    if fmt == "parquet":
        if out is None:
            raise InputError("--format parquet needs --out PATH")
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InputError("--format parquet needs pyarrow (pip install pyarrow); "
                             "use --format csv") from None
    with ResultStore(store_path, create=False, readonly=True) as st:
        df = st.replica_table() if args.replicas else st.table()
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
        what = (f"{len(df)} scenes ({int(df['replicas'].sum())} runs)" if args.replicas
                else f"{len(df)} runs")
        print(f"wrote {what} x {len(df.columns)} columns to {out} ({fmt})")
    return 0


def _add_export(sub, common) -> None:
    e = sub.add_parser("export", parents=[common], help="the store as a CSV or Parquet table",
                       description="One row per stored run: scene, inputs, numbers. A run's "
                       "X_err is its own block-jackknife error, which can understate the "
                       "scatter of a run too short to bound it (docs/accuracy.md); "
                       "--replicas combines each scene's replicas instead.")
    e.add_argument("store", metavar="STORE", help="SQLite store")
    e.add_argument("--out", "-o", metavar="PATH",
                   help="file to write, .csv or .parquet (default: CSV on stdout)")
    e.add_argument("--format", metavar="{csv,parquet}", choices=("csv", "parquet"),
                   help="default: from the --out suffix (.csv, .parquet/.pq)")
    e.add_argument("--replicas", action="store_true",
                   help="one row per scene (and run length, engine): the mean over its "
                   "replicas, X_err their spread, the calibrated error bar (a sweep grid's "
                   "replicas = N; nan with fewer than 2)")
    e.set_defaults(func=cmd_export)


# --- continuum ----------------------------------------------------------------------------
CONTINUUM_MAX_HEIGHTS = 10_000
_CONTINUUM_COLUMNS = ("H_over_Rs", "S_open", "Rc_over_Rs", "S_closed", "htop_over_Rs",
                      "global_branch")


def _continuum_task(height):
    """One height's row of :func:`~shearzone_graph.continuum.unger_curves`, or, for
    ``None``, the transition (so a pool computes it beside the curves)."""
    from . import continuum

    if height is None:
        return continuum.unger_transition()
    return tuple(continuum.unger_curves([height]).iloc[0])


def cmd_continuum(args) -> int:
    import numpy as np
    import pandas as pd

    from .executor import LocalExecutor

    if args.min > args.max:
        raise InputError(f"--min {args.min:g} is above --max {args.max:g}: the range is "
                         "reversed")
    if args.min == args.max and args.num > 1:
        raise InputError(f"--min = --max = {args.min:g} is an empty range for --num "
                         f"{args.num}; give --num 1 or a wider range")
    out = writable_file(args.out, "--out", suffixes=(".csv",), replaces=("text",))
    heights = [float(h) for h in np.linspace(args.min, args.max, args.num)]
    bar = None
    if _show_progress(args):
        from tqdm.auto import tqdm

        bar = tqdm(total=len(heights) + 1, desc="heights", unit="H", leave=False)
    rows, transition = {}, None
    # The transition does not depend on the heights: computed once per process (an API user
    # calling main() again, or a test, has it already).
    rays = sys.modules.get("shearzone_graph.continuum.rays")
    if rays is not None and rays.unger_transition.cache_info().currsize:
        transition = rays.unger_transition()
    tasks = heights if transition is not None else [None, *heights]
    if bar is not None:
        bar.total = len(tasks)
    # The heights are independent: a pool computes them in parallel (results do not
    # depend on the number of workers), the transition alongside.
    with LocalExecutor(args.jobs, preload=("shearzone_graph.continuum.rays",)) as ex:
        try:
            for height, value, error in ex.imap_unordered(_continuum_task, tasks):
                if error is not None:
                    raise error
                if height is None:
                    transition = value
                else:
                    rows[height] = value
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
    df = pd.DataFrame([rows[h] for h in heights], columns=_CONTINUUM_COLUMNS)
    _atomic_write(out, df.to_csv(index=False))
    t = transition
    if args.verbosity >= 0:
        print(f"wrote {len(df)} rows to {out}; switch H/R_s = {t.switch:.6f}, hysteresis "
              f"[{t.closed_appears:.6f}, {t.open_vanishes:.6f}]")
    return 0


def _add_continuum(sub, common) -> None:
    from .continuum import RATIO_RANGE

    lo, hi = RATIO_RANGE
    c = sub.add_parser("continuum", parents=[common],
                       help="the alpha = 1 Unger-model curves (CSV)",
                       description="The continuum (Unger) model's open and closed bands "
                                   "against H/R_s, written as CSV, and its switch point and "
                                   f"hysteresis range. H/R_s in [{lo:g}, {hi:g}], the range "
                                   "the solver is validated for.")
    c.add_argument("--out", required=True, metavar="CSV", help="CSV file to write")
    c.add_argument("--min", type=float_between(lo, hi), default=lo, metavar="H/R_S",
                   help=f"smallest H/R_s (default {lo:g})")
    c.add_argument("--max", type=float_between(lo, hi), default=hi, metavar="H/R_S",
                   help=f"largest H/R_s (default {hi:g})")
    c.add_argument("--num", type=int_at_least(1, CONTINUUM_MAX_HEIGHTS), default=150,
                   metavar="N", help="number of heights, evenly spaced (default 150)")
    c.add_argument("--jobs", "-j", type=int_at_least(1), default=None, metavar="N",
                   help="worker processes (default: one per CPU)")
    c.set_defaults(func=cmd_continuum)


# --- conformance --------------------------------------------------------------------------
def _export_conformance(args) -> int:
    """The corpus into a fresh folder beside ``FOLDER``, renamed into place when complete."""
    import shutil

    from .conformance import export_corpus

    target = Path(args.folder)
    if target.exists():
        if not target.is_dir():
            raise InputError(f"FOLDER: {str(target)!r} exists and is not a folder")
        if any(target.iterdir()) and not (target / "corpus.json").is_file():
            raise InputError(f"FOLDER: {str(target)!r} is not empty and holds no corpus; "
                             "give a new or empty folder (an existing corpus is replaced)")
    parent = writable_folder(target.parent if str(target.parent) else Path("."), "FOLDER")
    work = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".part", dir=parent))
    try:
        n = export_corpus(work, quick=args.quick, progress=_show_progress(args))
        old = None
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=parent))
            target.rename(old / "corpus")
        work.rename(target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:   # nothing half-written: the partial corpus goes
        shutil.rmtree(work, ignore_errors=True)
        raise
    if args.verbosity >= 0:
        print(f"wrote {n} cases to {target}")
    return 0


def _check_conformance(args) -> int:
    import shlex
    import shutil

    from . import conformance

    folder = Path(args.folder)
    if not folder.is_dir():
        raise InputError(f"FOLDER: {str(folder)!r} is not a folder (write one with "
                         "'shearzone conformance export FOLDER')")
    if not (folder / "corpus.json").is_file():
        raise InputError(f"FOLDER: {str(folder)!r} holds no corpus.json (write one with "
                         "'shearzone conformance export FOLDER')")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise InputError(f"--timeout must be a number of seconds > 0, got {args.timeout:g}")
    try:
        argv = shlex.split(args.command)
    except ValueError as exc:
        raise InputError(f"--command {args.command!r}: {exc}") from None
    if not argv:
        raise InputError("--command is empty")
    if shutil.which(argv[0]) is None:
        raise InputError(f"--command: {argv[0]!r} is not an executable program "
                         "(give a path or a command on PATH)")
    try:
        return conformance.run(args)
    except ValueError as exc:   # a corpus this version cannot read
        raise InputError(f"FOLDER: {exc}") from None


def cmd_conformance(args) -> int:
    """``shearzone conformance export|check``: the corpus for engines written elsewhere."""
    if args.conformance_command == "export":
        return _export_conformance(args)
    return _check_conformance(args)


def _add_conformance(sub, common) -> None:
    from .conformance import add_arguments

    c = sub.add_parser("conformance", parents=[common],
                       help="a corpus of cases for engines in other languages, and its checker",
                       description="export FOLDER writes the oracle's bands for every variant "
                                   "and extreme; check FOLDER --command CMD runs CMD CASE_DIR "
                                   "on each case and compares its band (docs/conformance.md).")
    add_arguments(c)
    # -v/-q after the action too (`conformance export DIR -q`), on top of the shared ones
    for action in c._subparsers._group_actions:
        for p in action.choices.values():
            g = p.add_argument_group("messages")
            g.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                           help="more messages (-vv for debugging)")
            g.add_argument("-q", "--quiet", action="count", default=argparse.SUPPRESS,
                           help="only errors; no summary, no progress bar")
    c.set_defaults(func=cmd_conformance)


# --- tools of the checkout: validate, bench -----------------------------------------------
def _checkout(tool: str) -> Path | None:
    """The source tree holding ``tool/__main__.py`` beside this package, if there is one."""
    root = Path(__file__).resolve().parents[1]
    return root if (root / tool / "__main__.py").is_file() else None


def _parent_death_signal():
    """Linux: a function that, called in a child before exec, gives it SIGKILL when this
    process dies (``PR_SET_PDEATHSIG``; the tools run in their own process group). Looked up
    here, in the parent: the child, between fork and exec, imports nothing."""
    if sys.platform != "linux":
        return None
    try:
        import ctypes

        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    parent = os.getpid()

    def die_with_parent() -> None:  # pragma: no cover - runs in the child, before exec
        prctl(1, signal.SIGKILL)
        if os.getppid() != parent:   # the parent had already gone: nobody would stop us
            os._exit(1)

    return die_with_parent


def _run_tool(tool: str, command: str, argv: list[str]) -> int:
    """``python -m TOOL ARGV`` of the checkout, with the program name ``shearzone COMMAND``.

    The tool runs in the caller's working folder, so its relative paths (``--out o/b``) are
    the user's, as for every other subcommand; the checkout is found through ``PYTHONPATH``,
    and ``-P`` keeps a folder of the same name in the working folder from shadowing it.
    The tool runs in its own process group, so an interrupt reaches this
    process alone, which passes it on: to a tool that is ready (it answers
    with its own one line), or, while the tool is still starting up, by
    stopping it (this process then says ``interrupted``).
    """
    root = _checkout(tool)
    if root is None:
        raise InputError(f"no checkout: {tool}/ is not beside the package in "
                         f"{Path(__file__).resolve().parents[1]}; it lives in the source tree "
                         "(git clone, then pip install -e .)")
    fd, ready_name = tempfile.mkstemp(prefix=f"shearzone-{tool}-", suffix=".ready")
    os.close(fd)
    ready = Path(ready_name)
    ready.unlink()
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(root), *filter(None, [env.get("PYTHONPATH")])])
    env[PROG_ENV] = f"shearzone {command}"
    env[READY_ENV] = str(ready)
    proc = None
    try:
        try:
            # Held while the child starts: an interrupt raised inside Popen (in its wait for
            # the exec, or in an at-fork handler) would leave a started child unknown to
            # this process, to run to its end after "interrupted". Held, it acts below.
            with held():
                proc = subprocess.Popen([sys.executable, "-P", "-m", tool, *argv],
                                        env=env, process_group=0,
                                        preexec_fn=_parent_death_signal())
            rc = proc.wait()
        except KeyboardInterrupt as exc:
            if proc is None:
                raise
            if not ready.exists():
                proc.kill()
                proc.wait()
                raise
            proc.send_signal(getattr(exc, "signum", signal.SIGINT))
            try:
                rc = proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                rc = proc.wait()
    finally:
        ready.unlink(missing_ok=True)
    return 128 - rc if rc < 0 else rc


def cmd_validate(args) -> int:
    """``python -m validation`` of the checkout (the paper's figures and claims)."""
    return _run_tool("validation", "validate", args.rest)


def cmd_bench(args) -> int:
    """``python -m benchmarks`` of the checkout (the engines timed side by side)."""
    return _run_tool("benchmarks", "bench", args.rest)


def _add_tools(sub, common) -> None:
    sub.add_parser("validate", add_help=False,
                   help="the paper's figures and claims (python -m validation of a checkout)",
                   description="Runs python -m validation in the checkout with these "
                               "arguments: list | run [NAME ...] [--form quick|full] "
                               "[--out DIR]; shearzone validate --help lists them.")
    sub.add_parser("bench", add_help=False,
                   help="engine benchmarks (python -m benchmarks of a checkout)",
                   description="Runs python -m benchmarks in the checkout with these "
                               "arguments; shearzone bench --help lists them.")


#: The subcommands, in the order ``shearzone --help`` lists them.
_COMMANDS = (_add_run, _add_sweep, _add_export, _add_continuum, _add_conformance,
             _add_tools)
#: Subcommands whose arguments belong to a tool run in a subprocess.
_PASSTHROUGH = {"validate": cmd_validate, "bench": cmd_bench}


# --- parser -------------------------------------------------------------------------------
def _version() -> str:
    from ._version import __version__

    return __version__


class _CommandListFormatter(argparse.HelpFormatter):
    """Keeps every command's help on its own line (``conformance`` is the longest name)."""

    def __init__(self, prog, **kw):
        super().__init__(prog, **kw)
        self._action_max_length = max(self._action_max_length, 4 + len("conformance"))


def build_parser() -> argparse.ArgumentParser:
    """The ``shearzone`` parser, every subcommand included."""
    common = Parser(add_help=False)
    g = common.add_argument_group("messages")
    g.add_argument("-v", "--verbose", action="count", default=0,
                   help="more messages (-vv for debugging)")
    g.add_argument("-q", "--quiet", action="count", default=0,
                   help="only errors; no summary, no progress bar")

    p = Parser(prog="shearzone",
               formatter_class=_CommandListFormatter,
               description="The lattice model of shear zones in split-bottom granular flow "
                           "(Torok, Unger, Kertesz, Wolf, PRE 75, 011305).")
    p.add_argument("--version", action="version", version=f"shearzone-graph {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for add in _COMMANDS:
        add(sub, common)
    return p


def _user_errors() -> tuple[type[BaseException], ...]:
    """Exception types that are the user's input, reported in one line with exit status 2."""
    from .config import ConfigError
    from .sizing import LatticeTooLarge
    from .store import StoreError
    from .sweep import ExecutorError

    return (InputError, ConfigError, StoreError, ExecutorError, LatticeTooLarge)


def _terminated(signum, frame):
    raise _Interrupted(signum)


#: Set once an interrupt has been reported: the process is on its way out.
_stopping = False
#: The exit status of the interrupt reported, for :func:`_leave_after_interrupt`.
_interrupt_status: int | None = None


def _resend(signum: int) -> None:
    if not _stopping:
        os.kill(os.getpid(), signum)


def _unraisable(hook):
    """``sys.unraisablehook`` that gives a swallowed interrupt a second chance.

    An interrupt that lands in a finaliser or a weakref callback (logging's,
    the garbage collector's) is "ignored" by Python and the program would
    carry on; the signal is sent again, to land where it can unwind.
    """
    def on_unraisable(unraisable):
        exc = unraisable.exc_value
        if _stopping:
            # The interrupt has had its one line: what a half-done import or a finaliser
            # raises while the interpreter winds down is a consequence, not news.
            return
        if isinstance(exc, KeyboardInterrupt):
            import threading

            # from another thread: the handler then runs in the main thread's own code;
            # not once the interrupt has been reported (it would land in the interpreter's
            # shutdown, where the default action kills the process)
            t = threading.Timer(0.01, _resend, (getattr(exc, "signum", signal.SIGINT),))
            t.daemon = True
            t.start()
            return
        hook(unraisable)

    on_unraisable.wraps_interrupts = True
    return on_unraisable


def _install_signal_handlers(announce: bool = True) -> None:
    """SIGTERM (a batch system's kill, ``kill PID``) unwinds like Ctrl-C: workers are
    stopped and stores closed; runs already committed stay committed.

    With ``announce``, the caller's ready file (``SHEARZONE_READY_FILE``) is created last;
    only :func:`guarded` announces, from inside its ``try``, so a signal that arrives as
    the file appears still gets the one line."""
    try:
        signal.signal(signal.SIGTERM, _terminated)
        if signal.getsignal(signal.SIGINT) is signal.SIG_DFL:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    except ValueError:  # not the main thread (embedded use): leave the handlers alone
        pass
    if not getattr(sys.unraisablehook, "wraps_interrupts", False):
        sys.unraisablehook = _unraisable(sys.unraisablehook)
    ready = os.environ.get(READY_ENV) if announce else None
    if ready:
        try:
            Path(ready).touch()
        except OSError:
            pass


def guarded(prog: str, fn: Callable[[], int], errors: tuple = ()) -> int:
    """Run ``fn()`` as a command named ``prog``: its exit status, or one line on stderr.

    A user error (``InputError``, a configuration or store error, or one of
    ``errors``) gives ``prog: error: MESSAGE`` and status 2; an interrupt
    (Ctrl-C, SIGTERM) gives ``prog: interrupted`` and 128 + the signal number;
    a closed pipe on stdout ends quietly with status 0.

    Parameters
    ----------
    prog : str
        Program name, as the user typed it (``"shearzone validate"``).
    fn : callable
        The command's work; returns the exit status.
    errors : tuple of exception types
        Further exception types to report as user errors.

    Returns
    -------
    int
    """
    try:
        # inside the try: a signal that lands while the handlers are (re)installed, just
        # after a caller's ready file appeared, still gets the one line
        _install_signal_handlers()
        status = int(fn() or 0)
        if sys.stdout is not None:   # None: started with stdout closed (`>&-`)
            sys.stdout.flush()   # here, not at exit: a full disk or a closed stream gets its line
        return status
    except KeyboardInterrupt as exc:
        global _stopping
        _stopping = True
        signum = getattr(exc, "signum", signal.SIGINT)
        what = "interrupted" if signum == signal.SIGINT else \
            f"stopped by {signal.Signals(signum).name}"
        note = getattr(exc, "shearzone_note", "")
        print(f"{prog}: {what}" + (f"; {note}" if note else ""), file=sys.stderr)
        global _interrupt_status
        _interrupt_status = 128 + int(signum)
        return 128 + int(signum)
    except BrokenPipeError:  # `shearzone export s.sqlite | head`
        # Python flushes stdout at exit: point it at /dev/null so that flush is quiet too.
        _stdout_to_devnull()
        return 0
    except OSError as exc:
        # a stream or a file that cannot be written (`> /dev/full`, a full disk): one line,
        # status 1; what was written before stays written
        stream = isinstance(exc, _StreamError)
        where = "standard output" if stream else (f"{exc.filename!r}" if exc.filename
                                                   else "a file")
        _say(f"{prog}: error: cannot write {where}: {exc.strerror or exc}")
        if stream:
            _stdout_to_devnull()
        return 1
    except Exception as exc:
        try:
            user = _user_errors() + tuple(errors)
        except KeyboardInterrupt:
            raise
        if isinstance(exc, user):
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return 2
        raise


def _subcommand_names(parser) -> list[str]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return list(action.choices)
    return []


class _StreamError(OSError):
    """Standard output could not take what was written to it."""


class _GuardedStdout:
    """``sys.stdout`` of the console script: a failed write or flush raises
    :class:`_StreamError`, so :func:`guarded` can tell it from a file that failed."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        try:
            return self._stream.write(text)
        except OSError as exc:
            raise _StreamError(exc.errno, exc.strerror) from exc

    def flush(self):
        try:
            return self._stream.flush()
        except OSError as exc:
            raise _StreamError(exc.errno, exc.strerror) from exc

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _stdout_to_devnull() -> None:
    """Point stdout at /dev/null, so that the interpreter's flush at exit is quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        pass


def _say(line: str) -> None:
    """``line`` on stderr, if stderr can take it (``2> /dev/full`` cannot)."""
    try:
        print(line, file=sys.stderr)
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


def _leave_after_interrupt() -> None:
    """``atexit``, last: once an interrupt has been reported, leave with its status.

    A ``KeyboardInterrupt`` that passed through some C code on its way (an
    import, in the first second) leaves a mark in the interpreter, which then
    kills itself with SIGINT at exit, after the one line: status -2 instead of
    130. The other exit handlers have run by now; what remains is the
    interpreter's own teardown, whose finalisers have nothing to say.
    """
    if _interrupt_status is not None:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(_interrupt_status)


def main(argv=None) -> int:
    """Entry point of the ``shearzone`` console script; returns the exit status.

    With no ``argv`` (the console script, ``python -m shearzone_graph.cli``)
    this process is the command, and an interrupt ends it with 128 + the signal
    number whatever the interpreter does at exit.
    """
    owns_process = argv is None
    if owns_process:
        import atexit

        atexit.register(_leave_after_interrupt)   # first registered, so run last
    _install_signal_handlers(announce=False)      # guarded() below says when it is ready
    if owns_process:
        # an ASCII-only terminal or PYTHONIOENCODING=ascii: what cannot be encoded is escaped,
        # not a UnicodeEncodeError after the work is done
        for stream in (sys.stdout, sys.stderr):
            if hasattr(stream, "reconfigure"):
                stream.reconfigure(errors="backslashreplace")
        if not isinstance(sys.stdout, _GuardedStdout) and sys.stdout is not None:
            sys.stdout = _GuardedStdout(sys.stdout)
    argv = sys.argv[1:] if argv is None else list(argv)
    command = argv[0] if argv and not argv[0].startswith("-") else None

    def work() -> int:
        if command in _PASSTHROUGH:
            # The tool owns its arguments (and its --help): hand it everything after the name.
            return _PASSTHROUGH[command](argparse.Namespace(command=command, rest=argv[1:]))
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # argparse: --help, --version, or a usage error (status 2)
            return int(exc.code or 0)
        if not getattr(args, "func", None):
            names = ", ".join(n for n in _subcommand_names(parser))
            raise InputError(f"COMMAND: give one of {names} ('shearzone --help' says what "
                             "each does)")
        args.verbosity = args.verbose - args.quiet
        _setup_logging(args.verbosity)
        return args.func(args)

    status = guarded("shearzone" + (f" {command}" if command else ""), work)
    if not owns_process:   # called from Python, which carries on after an interrupt
        global _stopping, _interrupt_status
        _stopping, _interrupt_status = False, None
    else:
        # The work is done and its status known. A signal from now on would find the
        # interpreter's teardown, which puts the default action back for every handler set
        # from Python (not for SIG_IGN), and kill the process with no line (status -15): it
        # is ignored instead, and the command leaves with its own status, as if it had ended
        # a moment before the signal. (Masking would not do: numpy's BLAS threads would
        # take the signal.)
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, signal.SIG_IGN)
    return status


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
