"""Large lattices: one band per engine with its peak memory, and a long run.

``python -m benchmarks scale --sizes 600 2400``: for every size (``H = 0.75
R_s``), path variant and engine that can serve it, a fresh process builds a
:class:`~shearzone_graph.Simulation` (the graph and the engine's state), times
its first band (a full solve) and ``--bands`` more band steps
(``Simulation.step``), and reports its peak resident memory (``ru_maxrss``)
next to the estimate of :mod:`shearzone_graph.sizing`. One process at a time.
Growth exponents of the time per band and of the peak memory in sites are
fitted over the sizes.

``python -m benchmarks run --split-radius 1200 --fill-height 900 --bands 10000``:
one run of the dynamics with the fastest engine (``auto``), timed end to end
(bands and analysis), with its peak memory and the fitted zone.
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

from .machine import describe, machine_info

ROOT = Path(__file__).resolve().parents[1]


def _rss_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # Linux: KiB


def child(R: int, H: int, paths: str, engine: str, bands: int, seed: int) -> dict:
    """Measure one (scene, engine) in this process (called in a fresh process)."""
    from shearzone_graph import Scene, Simulation
    from shearzone_graph.sizing import estimate

    scene = Scene(split_radius=R, fill_height=H, paths=paths)
    warm = Scene(split_radius=6, fill_height=4, paths=paths)    # compiled kernels loaded
    Simulation(warm, engine=engine, seed=0).run(2, progress=False)
    base = _rss_mib()
    t = time.perf_counter()
    sim = Simulation(scene, engine=engine, seed=seed)
    setup = time.perf_counter() - t
    t = time.perf_counter()
    sim.step()
    first = time.perf_counter() - t
    steps = []
    before = dict(sim.timings)
    for _ in range(bands):
        t = time.perf_counter()
        sim.step()
        steps.append(time.perf_counter() - t)
    parts = {k: (sim.timings[k] - before[k]) / max(bands, 1)
             for k in ("solve", "observe", "refresh")}
    est = estimate(scene, engine)
    return {"R_s": R, "H": H, "paths": paths, "engine": engine, "n_sites": scene.n_sites,
            "n_arcs": est.n_arcs, "setup_s": setup, "first_band_s": first,
            "band_step_s": float(np.median(steps)) if steps else None, "bands": bands,
            "parts_s": parts, "peak_MiB": _rss_mib(), "peak_over_start_MiB": _rss_mib() - base,
            "estimate_MiB": est.total / 2**20,
            "estimate_parts_MiB": {k: v / 2**20 for k, v in est.parts.items()}}


def _run_child(args_list) -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH")
                                     else "")
    out = subprocess.run([sys.executable, "-m", "benchmarks", "scale", "--child", *args_list],
                         env=env, capture_output=True, text=True)
    if out.returncode != 0:
        return {"error": (out.stderr.strip().splitlines() or ["failed"])[-1]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def _fit(pts):
    if len(pts) < 2:
        return None
    n, y = np.array(pts, dtype=float).T
    return float(np.polyfit(np.log(n), np.log(y), 1)[0])


def main_scale(argv=None, prog="python -m benchmarks scale") -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[1])
    ap.add_argument("--sizes", type=int, nargs="+", default=[300, 600, 1200, 2400])
    ap.add_argument("--paths", nargs="+", default=["free", "directed"],
                    choices=["free", "directed"])
    ap.add_argument("--engines", nargs="+", default=None, help="default: every engine that "
                    "serves the scene (networkx only up to R_s = 150)")
    ap.add_argument("--bands", type=int, default=5, help="band steps after the first band")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--markdown", type=Path, default=None)
    ap.add_argument("--child", nargs=6, default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        R, H, paths, engine, bands, seed = args.child
        print(json.dumps(child(int(R), int(H), paths, engine, int(bands), int(seed))))
        return 0
    from shearzone_graph import Scene
    from shearzone_graph.engines import get_engine, registered

    info = machine_info()
    print(f"machine: {describe(info)}", flush=True)
    rows = []
    print(f"{'R_s':>5} {'H':>5} {'paths':>8} {'engine':<12} {'sites':>9} {'setup s':>8} "
          f"{'1st band s':>10} {'band s':>8} {'peak MiB':>9} {'added':>7} {'estimate':>9}")
    for R in args.sizes:
        H = round(0.75 * R)
        for paths in args.paths:
            scene = Scene(split_radius=R, fill_height=H, paths=paths)
            names = args.engines or [n for n in registered() if n != "networkx" or R <= 150]
            for eng in names:
                if get_engine(eng, scene).unsupported(scene) is not None:
                    continue
                r = _run_child([str(R), str(H), paths, eng, str(args.bands), str(args.seed)])
                r.update({"R_s": R, "H": H, "paths": paths, "engine": eng})
                rows.append(r)
                if "error" in r:
                    print(f"{R:>5} {H:>5} {paths:>8} {eng:<12} error: {r['error']}", flush=True)
                    continue
                bs = r["band_step_s"]
                print(f"{R:>5} {H:>5} {paths:>8} {eng:<12} {r['n_sites']:>9} {r['setup_s']:>8.2f} "
                      f"{r['first_band_s']:>10.3f} {bs if bs is not None else float('nan'):>8.4f} "
                      f"{r['peak_MiB']:>9.0f} {r['peak_over_start_MiB']:>7.0f} "
                      f"{r['estimate_MiB']:>9.0f}", flush=True)
    ex = {}
    for key in ("band_step_s", "first_band_s", "peak_over_start_MiB"):
        by = {}
        for r in rows:
            if "error" not in r and r.get(key):
                by.setdefault(f"{r['engine']}/{r['paths']}", []).append((r["n_sites"], r[key]))
        ex[key] = {k: _fit(v) for k, v in by.items() if _fit(v) is not None}
    print("growth exponents in sites (least squares over the sizes):")
    for key, d in ex.items():
        for k, v in sorted(d.items()):
            print(f"  {key:<13s} {k:<22s} k = {v:.2f}")
    info["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    doc = {"command": " ".join([prog] + list(argv or [])), "machine": info, "rows": rows,
           "exponents": ex}
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench_scale.json").write_text(json.dumps(doc, indent=1, default=float))
        print(f"wrote {args.out / 'bench_scale.json'}")
    if args.markdown:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(scale_markdown(doc))
        print(f"wrote {args.markdown}")
    return 0


def scale_markdown(doc) -> str:
    out = [f"Generated by `{doc['command']}` on {describe(doc['machine'])}; one process per row, "
           "one at a time.\n",
           "| R_s | H | paths | engine | sites | arcs | set-up (s) | first band (s) | "
           "band step (s) | peak RSS (MiB) | over the start (MiB) | estimate (MiB) |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        if "error" in r:
            out.append(f"| {r['R_s']} | {r['H']} | {r['paths']} | {r['engine']} | "
                       f"error: {r['error']} ||||||||")
            continue
        bs = r["band_step_s"]
        out.append(f"| {r['R_s']} | {r['H']} | {r['paths']} | {r['engine']} | {r['n_sites']} | "
                   f"{r['n_arcs']} | {r['setup_s']:.2f} | {r['first_band_s']:.3f} | "
                   f"{bs:.4f} | {r['peak_MiB']:.0f} | {r['peak_over_start_MiB']:.0f} | "
                   f"{r['estimate_MiB']:.0f} |")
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


def main_run(argv=None, prog="python -m benchmarks run") -> int:
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[2])
    ap.add_argument("--split-radius", type=int, default=1200)
    ap.add_argument("--fill-height", type=int, default=900)
    ap.add_argument("--disorder", type=float, default=0.5)
    ap.add_argument("--paths", default="free", choices=["free", "directed"])
    ap.add_argument("--bands", type=int, default=10_000)
    ap.add_argument("--engine", default="auto")
    ap.add_argument("--seed", type=int, default=2007)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    from shearzone_graph import Scene, Simulation
    from shearzone_graph.sizing import estimate

    info = machine_info()
    print(f"machine: {describe(info)}", flush=True)
    scene = Scene(split_radius=args.split_radius, fill_height=args.fill_height,
                  disorder=args.disorder, paths=args.paths)
    t0 = time.perf_counter()
    sim = Simulation(scene, engine=args.engine, seed=args.seed)
    setup = time.perf_counter() - t0
    print(f"scene {scene.describe() if hasattr(scene, 'describe') else scene}; "
          f"{scene.n_sites} sites; engine {sim.engine_name}; estimate "
          f"{estimate(scene, sim.engine_name).gib:.2f} GiB", flush=True)
    t1 = time.perf_counter()
    done = 0
    chunk = max(1, args.bands // 10)
    while done < args.bands:
        k = min(chunk, args.bands - done)
        sim.run(k, progress=False)
        done += k
        print(f"  {done:>6} bands  {time.perf_counter() - t1:8.1f} s", flush=True)
    bands_s = time.perf_counter() - t1
    t2 = time.perf_counter()
    res = sim.result()
    analysis = time.perf_counter() - t2
    total = time.perf_counter() - t0
    sm = res.summary()
    doc = {"command": " ".join([prog] + list(argv or [])), "machine": info,
           "scene": scene.to_dict(), "engine": sim.engine_name, "bands": args.bands,
           "setup_s": setup, "bands_s": bands_s, "analysis_s": analysis, "total_s": total,
           "bands_per_s": args.bands / bands_s, "peak_MiB": _rss_mib(),
           "timings": dict(sim.timings),
           "summary": {k: sm[k] for k in ("R_c", "R_c_err", "W", "W_err", "m", "burn_in")
                       if k in sm}}
    print(f"total {total:.1f} s (set-up {setup:.1f} s, {args.bands} bands {bands_s:.1f} s = "
          f"{doc['bands_per_s']:.1f} bands/s, analysis {analysis:.1f} s); peak "
          f"{doc['peak_MiB']:.0f} MiB", flush=True)
    tt = sum(sim.timings.values())
    print("  parts: " + ", ".join(f"{k} {v:.1f} s ({100 * v / tt:.0f}%)"
                                  for k, v in sim.timings.items()))
    print("  " + ", ".join(f"{k} = {v:.4g}" if isinstance(v, float) else f"{k} = {v}"
                           for k, v in doc["summary"].items()))
    info["load_average_end"] = [round(x, 2) for x in os.getloadavg()]
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench_run.json").write_text(json.dumps(doc, indent=1, default=float))
        print(f"wrote {args.out / 'bench_run.json'}")
    return 0
