"""Large lattices: one band per engine with its peak memory.

``python -m benchmarks scale --sizes 600 2400``: for every size (``H = 0.75
R_s``), path variant and engine that can serve it, a fresh process builds a
:class:`~shearzone_graph.Simulation` (the graph and the engine's state), times
its first band (a full solve), ``--burn`` band steps, and ``--bands`` timed
band steps (``Simulation.step``), and reports its peak resident memory (``ru_maxrss``)
next to the estimate of :mod:`shearzone_graph.sizing`. One process at a time.
Growth exponents of the time per band and of the peak memory in sites are
fitted over the sizes. A scene this machine cannot hold is refused by
:mod:`shearzone_graph.sizing` (reported in its row, nothing allocated).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from .machine import describe, finish, machine_info, progress, scene_or_error

ROOT = Path(__file__).resolve().parents[1]


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # Linux: KiB


def child(R: int, H: int, paths: str, engine: str, bands: int, seed: int, burn: int = 0,
          alpha: float = 0.5) -> dict:
    """Measure one (scene, engine) in this process (called in a fresh process)."""
    from shearzone_graph import Scene, Simulation
    from shearzone_graph.sizing import estimate

    scene = Scene(split_radius=R, fill_height=H, paths=paths, disorder=alpha)
    warm = Scene(split_radius=6, fill_height=4, paths=paths)    # compiled kernels loaded
    Simulation(warm, engine=engine, rng=0).run(2, progress=False)
    base = _rss_mib()
    t = time.perf_counter()
    sim = Simulation(scene, engine=engine, rng=seed)
    setup = time.perf_counter() - t
    t = time.perf_counter()
    sim.step()
    first = time.perf_counter() - t
    for _ in range(burn):
        sim.step()
    steps = []
    before = dict(sim.timings)
    for _ in range(bands):
        t = time.perf_counter()
        sim.step()
        steps.append(time.perf_counter() - t)
    parts = {k: (sim.timings[k] - before[k]) / max(bands, 1)
             for k in ("solve", "observe", "refresh")}
    est = estimate(scene, engine)
    bound = estimate(scene, engine, bands=1 + burn + bands, runtime=True)
    return {"R_s": R, "H": H, "paths": paths, "engine": engine, "n_sites": scene.n_sites,
            "alpha": alpha, "upper_bound_MiB": bound.total / 2**20,
            "n_arcs": est.n_arcs, "setup_s": setup, "first_band_s": first,
            "band_step_s": float(np.median(steps)) if steps else None, "bands": bands,
            "burn_in": burn,
            "parts_s": parts, "peak_MiB": _rss_mib(), "peak_over_start_MiB": _rss_mib() - base,
            "estimate_MiB": est.total / 2**20,
            "estimate_parts_MiB": {k: v / 2**20 for k, v in est.parts.items()}}


def _run_child(args_list) -> dict:
    from shearzone_graph.cli.kit import PROG_ENV, READY_ENV

    env = {k: v for k, v in os.environ.items() if k not in (PROG_ENV, READY_ENV)}
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                     else "")
    out = subprocess.run([sys.executable, "-m", "benchmarks", "scale", "--child", *args_list],
                         env=env, capture_output=True, text=True, check=False)
    if out.returncode in (130, -2):
        raise KeyboardInterrupt
    if out.returncode != 0:
        return {"error": (out.stderr.strip().splitlines() or ["failed"])[-1]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _fit(pts):
    if len(pts) < 2:
        return None
    n, y = np.array(pts, dtype=float).T
    return float(np.polyfit(np.log(n), np.log(y), 1)[0])


def build_parser(prog: str | None = None):
    """The parser of ``python -m benchmarks scale``."""
    from shearzone_graph.cli.kit import Parser, float_between, int_at_least, tool_prog
    from shearzone_graph.engines import registered

    ap = Parser(prog=prog or tool_prog("python -m benchmarks scale"),
                description=__doc__.split("\n\n")[1])
    ap.add_argument("--sizes", type=int_at_least(4, 100_000), nargs="+", metavar="R_S",
                    default=[300, 600, 1200, 2400], help="split radii (H = FILL_RATIO R_s)")
    ap.add_argument("--fill-ratio", type=float_between(0.01, 10.0), default=0.75,
                    metavar="H/R_S", help="H / R_s (default 0.75; the transition: 0.733)")
    ap.add_argument("--alpha", type=float_between(0.0, 1.0), default=0.5,
                    help="disorder (default 0.5)")
    ap.add_argument("--paths", nargs="+", default=["free", "directed"],
                    choices=["free", "directed"])
    ap.add_argument("--engines", nargs="+", default=None, choices=registered(), metavar="NAME",
                    help="default: every engine that serves the scene (networkx only up to "
                    f"R_s = 150); one of {', '.join(registered())}")
    ap.add_argument("--bands", type=int_at_least(0), default=5, metavar="N",
                    help="band steps after the first band")
    ap.add_argument("--burn", type=int_at_least(0), default=10, metavar="N",
                    help="band steps after the first band and before the timed ones")
    ap.add_argument("--seed", type=int_at_least(0), default=1, metavar="N")
    ap.add_argument("--out", default=None, metavar="DIR",
                    help="folder for bench_scale.json (checked before any work)")
    ap.add_argument("--markdown", default=None, metavar="FILE.md")
    ap.add_argument("--child", nargs=8, default=None, help=argparse.SUPPRESS)
    return ap


def run(args, prog: str, argv) -> int:
    """Measure every (size, paths, engine) in a fresh process each; ``argv`` is recorded."""
    from shearzone_graph.cli.kit import writable_file, writable_folder
    from shearzone_graph.engines import engines_for

    if args.child:
        R, H, paths, engine, bands, seed, burn, alpha = args.child
        print(json.dumps(child(int(R), int(H), paths, engine, int(bands), int(seed),
                               int(burn), float(alpha))))
        return 0
    out = writable_folder(args.out, "--out") if args.out is not None else None
    md = writable_file(args.markdown, "--markdown", (".md",)) if args.markdown else None
    plan = []
    for R in args.sizes:
        H = round(args.fill_ratio * R)
        for paths in args.paths:
            scene = scene_or_error("--sizes", split_radius=R, fill_height=H, paths=paths,
                                   disorder=args.alpha)
            serving = engines_for(scene)   # a plugin that fails to load is left out
            names = args.engines or [n for n in serving if n != "networkx" or R <= 150]
            plan += [(R, H, paths, eng) for eng in names if eng in serving]
    info = machine_info()
    print(f"machine: {describe(info)}", flush=True)
    rows = []
    print(f"{'R_s':>5} {'H':>5} {'paths':>8} {'engine':<12} {'sites':>9} {'setup s':>8} "
          f"{'1st band s':>10} {'band s':>8} {'peak MiB':>9} {'added':>7} {'estimate':>9} "
          f"{'bound':>7}")
    for i, (R, H, paths, eng) in enumerate(plan, 1):
        progress(prog, f"{i} of {len(plan)}: R_s = {R}, {paths} paths, {eng}")
        r = _run_child([str(R), str(H), paths, eng, str(args.bands), str(args.seed),
                        str(args.burn), repr(args.alpha)])
        r.update({"R_s": R, "H": H, "paths": paths, "engine": eng})
        rows.append(r)
        if "error" in r:
            print(f"{R:>5} {H:>5} {paths:>8} {eng:<12} error: {r['error']}", flush=True)
            continue
        bs = r["band_step_s"]
        print(f"{R:>5} {H:>5} {paths:>8} {eng:<12} {r['n_sites']:>9} {r['setup_s']:>8.2f} "
              f"{r['first_band_s']:>10.3f} {bs if bs is not None else float('nan'):>8.4f} "
              f"{r['peak_MiB']:>9.0f} {r['peak_over_start_MiB']:>7.0f} "
              f"{r['estimate_MiB']:>9.0f} {r['upper_bound_MiB']:>7.0f}", flush=True)
    ex = exponents(rows)
    if not any(ex.values()):
        print("growth exponents: not fitted (they need 2 sizes of an engine and paths)")
    else:
        print("growth exponents in sites (least squares over the sizes):")
        for key, d in ex.items():
            for k, v in sorted(d.items()):
                print(f"  {key:<19s} {k:<22s} k = {v:.2f}")
    finish(info)
    doc = {"command": " ".join([prog] + list(argv or [])), "machine": info, "rows": rows,
           "exponents": ex}
    if out is not None:
        (out / "bench_scale.json").write_text(json.dumps(doc, indent=1, default=float))
        print(f"wrote {out / 'bench_scale.json'}")
    if md is not None:
        md.write_text(scale_markdown(doc))
        print(f"wrote {md}")
    return 0


def exponents(rows) -> dict:
    """Least-squares ``k`` in ``y ~ n_sites^k`` per quantity and engine/paths (>= 2 sizes)."""
    ex = {}
    for key in ("band_step_s", "first_band_s", "peak_over_start_MiB"):
        by = {}
        for r in rows:
            if "error" not in r and r.get(key):
                by.setdefault(f"{r['engine']}/{r['paths']}", []).append((r["n_sites"], r[key]))
        ex[key] = {k: _fit(v) for k, v in by.items() if _fit(v) is not None}
    return ex


def main_scale(argv=None, prog: str | None = None) -> int:
    """``python -m benchmarks scale ARGV``."""
    from . import main

    return main(["scale", *(argv or [])], prog=prog)


def scale_table(rows) -> list[str]:
    """The large-lattice table, one row per scene and engine (``scale`` and docs/speed.md)."""
    out = ["| R_s | H | paths | engine | sites | arcs | set-up (s) | first band (s) | "
           "band step (s) | peak (MiB) | added (MiB) | estimate (MiB) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        head = f"| {r['R_s']} | {r['H']} | {r['paths']} | {r['engine']} | "
        if "error" in r:
            out.append(head + f"error: {r['error']} | | | | | | | |")
            continue
        bs = r["band_step_s"]
        out.append(head + f"{r['n_sites']} | {r['n_arcs']} | {r['setup_s']:.2f} | "
                   f"{r['first_band_s']:.3f} | {'-' if bs is None else f'{bs:.4f}'} | "
                   f"{r['peak_MiB']:.0f} | {r['peak_over_start_MiB']:.0f} | "
                   f"{r['estimate_MiB']:.0f} |")
    return out


def scale_markdown(doc) -> str:
    out = [(f"Generated by `{doc['command']}` on {describe(doc['machine'])}; one process per row, "
            "one at a time; peak is the peak resident set, added is over the process after "
            "start-up.\n")] + scale_table(doc["rows"])
    out.append("\nGrowth exponents k in y ~ n_sites^k:\n")
    out.append("| engine / paths | band step | first band | memory (peak RSS over the start) |")
    out.append("|---|---|---|---|")
    ex = doc["exponents"]
    keys = sorted(set().union(*[set(d) for d in ex.values()]))
    for k in keys:
        cells = [f"{ex[q][k]:.2f}" if k in ex[q] else "-"
                 for q in ("band_step_s", "first_band_s", "peak_over_start_MiB")]
        out.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"
