"""``shearzone run``: one scene, its numbers, result.json, CSV profiles and a figure.

With ``--replicas N`` (the default is :data:`DEFAULT_REPLICAS`) the bands are split
among independent replicas, and +- is their spread. A run estimated beyond
``budget.LIMIT_HOURS`` is refused unless ``--long``.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

from .. import budget
from .kit import (InputError, check_names, distinct_paths, int_at_least, show_progress,
                  writable_file, writable_folder)
from .outputs import (JSON_OURS, atomic_write, format_replicas, format_summary, json_text,
                      numbers, remove_stale, run_outputs, stale_outputs, write_run_outputs)

__all__ = ["DEFAULT_SCENE", "DEFAULT_HEIGHT_RATIO", "DEFAULT_REPLICAS", "add_run", "cmd_run",
           "weigh"]

log = logging.getLogger("shearzone_graph.cli")

# The scene `shearzone run` runs with no arguments: an open zone (H/R_s = 0.5)
# at the paper's best-matching disorder, a few seconds on one core with scipy.
DEFAULT_SCENE = {"split_radius": 60, "disorder": 0.5, "bands": 3000}
DEFAULT_HEIGHT_RATIO = 0.5  # H = round(0.5 R_s) unless H is given
#: Independent replicas of ``shearzone run`` unless ``--replicas`` (or ``--checkpoint``) says.
DEFAULT_REPLICAS = 4


def cmd_run(args) -> int:
    from ..config import run_config
    from ..dynamics import Simulation
    from ..options import RunOptions
    from ..scene import scene_arguments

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
    check_names(args.out, "--out")
    outputs = run_outputs(Path(args.out), replicas)
    # every path at once: no output is the --config, another output or the checkpoint
    distinct_paths(reads={"the --config (which this command reads)": args.config},
                   updates={"--checkpoint": args.checkpoint},
                   writes={"--json": args.json, **outputs})
    json_path = writable_file(args.json, "--json", replaces=("json",),
                              ours=JSON_OURS) if args.json else None
    ckpt = writable_file(args.checkpoint, "--checkpoint", replaces=("zip",)
                         ) if args.checkpoint else None
    # what the last run into --out wrote, read before this one writes over its result.json
    before = stale_outputs(Path(args.out))
    made_out = not Path(args.out).exists()
    out = writable_folder(args.out, "--out")
    if replicas > 1:
        return _run_replicas(args, cfg, replicas, out, made_out, json_path, before)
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
            try:   # the command runs with the default options: a run of others is not its
                sim.check_options(RunOptions(engine=cfg.engine or "scipy"),
                                  where=f"checkpoint {str(ckpt)!r}",
                                  remedy="shearzone run continues runs of the default "
                                         "options; continue it with simulate(..., "
                                         "resume=True)")
            except ValueError as exc:
                raise InputError(f"--checkpoint: {exc}") from None
            log.info("resuming %s at band %d", ckpt, sim.n)
        else:
            sim = Simulation(cfg.scene, engine=cfg.engine, rng=cfg.seed)
        t0 = time.perf_counter()
        if not sim.deterministic:
            weigh(args, budget.probe(sim, max(cfg.bands - sim.n, 0)))
        log.info("running %s bands on %s", cfg.bands, cfg.engine)
        try:
            sim.run_to(cfg.bands, progress=show_progress(args),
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
    written = write_run_outputs(out, res, cfg, wall, figure=not args.no_figure)
    left = remove_stale(out, before, written)
    if json_path is not None:
        atomic_write(json_path, json_text(numbers(res, cfg)))
        written.append(json_path)
    if args.verbosity >= 0:
        print(format_summary(res, wall))
        for note in res.notes:
            print(f"note     {note}")
        print(f"wrote    {', '.join(str(p) for p in written)}")
        _say_left(out, left)
    return 0


def _say_left(out: Path, left: list) -> None:
    """The note on files an earlier run into ``out`` wrote that were changed since, and kept."""
    if left:
        print(f"note     kept {', '.join(str(out / p) for p in left)}: written by an earlier "
              "run into this folder and changed since (remove them if they are not yours)")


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


def weigh(args, cost, what: str = "--bands: this run", fewer: str = "fewer bands",
           keeps: str = "with --checkpoint an interrupted run loses nothing") -> None:
    """Refuse a run (``what``: a sweep too) estimated beyond ``budget.LIMIT_HOURS`` unless
    ``--long``; say the estimate of one beyond ``budget.SAY_SECONDS``."""
    if not cost.measured:
        return
    if cost.seconds > budget.LIMIT_HOURS * 3600 and not args.long:
        raise InputError(f"{what} would take {cost.describe()}, more than "
                         f"{budget.LIMIT_HOURS:g} h; ask for {fewer}, or pass --long to run "
                         f"it anyway ({keeps})")
    if cost.seconds > budget.SAY_SECONDS and args.verbosity >= 0:
        print(f"estimate {cost.describe()}", file=sys.stderr, flush=True)


def _run_replicas(args, cfg, replicas: int, out: Path, made_out: bool, json_path,
                  before: dict) -> int:
    """``shearzone run`` with independent replicas: means and the replicas' spread.

    The ``--bands`` are split evenly among the replicas (each with its own burn-in);
    replica ``i`` runs from the ``i``-th spawned child of the seed and writes the usual
    files into ``OUT/replica_i``; ``OUT/result.json`` holds the combined numbers.
    """
    from ..analysis import NUMBER_KEYS
    from ..dynamics import run_replicas

    per = cfg.bands // replicas
    log.info("running %d replicas of %d bands on %s, %d jobs", replicas, per, cfg.engine,
             args.jobs)
    t0 = time.perf_counter()
    try:
        if cfg.scene.disorder < 1:
            from ..dynamics import Simulation

            # a run like the replicas', timed and thrown away (it builds only when needed)
            probe = _LazySimulation(lambda: Simulation(cfg.scene, engine=cfg.engine,
                                                       rng=cfg.seed), cfg.scene, cfg.engine)
            weigh(args, budget.probe(probe, per, runs=replicas, workers=args.jobs))
            del probe
        comb, results = run_replicas(cfg.scene, bands=per, replicas=replicas, engine=cfg.engine,
                                     rng=cfg.seed, jobs=args.jobs)
    except BaseException:
        if made_out and out.is_dir() and not any(out.iterdir()):
            out.rmdir()
        raise
    wall = time.perf_counter() - t0
    written, files = [], {}
    for i, res in enumerate(results):
        sub = out / f"replica_{i}"
        sub.mkdir(exist_ok=True)
        written += write_run_outputs(sub, res, cfg, wall, figure=not args.no_figure and i == 0,
                                     replica=(i, replicas), manifest=files, root=out)
    if not args.no_figure:   # replica 0's figure, titled as such, also as OUT/figure.png
        p = out / "figure.png"
        atomic_write(p, (out / "replica_0" / "figure.png").read_bytes(), files, out)
        written.append(p)
    combined = {"scene": cfg.scene.to_dict(), **{k: comb[k] for k in NUMBER_KEYS},
               "error": f"spread of {replicas} independent replicas (std / sqrt(n))",
               "replicas": replicas, "bands_per_replica": per,
               "bands": int(sum(r.bands for r in results)),
               "burn_in": [int(r.burn_in) for r in results],
               "stationary": all(r.stationary for r in results),
               "engine": results[0].engine, "engine_identities": results[0].engine_identities,
               "seed": results[0].seed, "version": results[0].version}
    combined.update({f"{k}_n": comb[f"{k}_n"] for k in ("R_c", "W", "h_top", "W_c", "m")})
    doc = {"config": cfg.to_dict(), "wall_seconds": wall, "combined": combined,
           "replicas": [r.summary() for r in results], "files": files}
    p = out / "result.json"
    atomic_write(p, json_text(doc))
    written.insert(0, p)
    left = remove_stale(out, before, written)
    if json_path is not None:
        atomic_write(json_path, json_text(combined))
        written.append(json_path)
    if args.verbosity >= 0:
        print(format_replicas(cfg.scene, comb, results, wall))
        for i, res in enumerate(results):
            # a replica's own jackknife is not what these errors are: no error_too_short
            for note in res.notes:
                if not note.startswith("error_too_short:"):
                    print(f"note     replica {i}: {note}")
        print(f"wrote    {out / 'result.json'}, "
              + ("" if args.no_figure else f"{out / 'figure.png'}, ")
              + f"{out}/replica_0..{replicas - 1}/"
              + (f", {json_path}" if json_path is not None else ""))
        _say_left(out, left)
    return 0


def add_run(sub, common) -> None:
    r = sub.add_parser("run", parents=[common], help="run one scene",
                       description="Run one scene, print its numbers, write result.json, CSV "
                                   "profiles and figure.png to --out. With no arguments: "
                                   "R_s = 60, H = 30, alpha = 0.5, 3000 bands.")
    r.add_argument("-c", "--config", metavar="TOML",
                   help="scene file with [scene] and [run] tables; flags override it")
    from ..scene import add_scene_arguments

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
