"""Every engine on the same scenes, in one process: one-shot calls and the band step.

Scenes: ``H = 0.75 R_s``, stencil 8, midpoint rule, ``alpha`` 0.5, free and
directed paths. Per scene and engine:

* ``bare``: ``scipy.sparse.csgraph.dijkstra`` from the split point on the
  graph's CSR, nothing else: the unit of every ratio.
* ``one-shot``: ``minimal_band(scene, u, engine)`` on a new field, the way a
  user checking their own engine calls it (the lattice's topology is built
  once per scene and cached; each call builds the weights and solves). Timed
  alternately with a bare solve (paired): ``one-shot / bare``.
* ``step``: ``Simulation.step`` in steady state after ``--burn`` bands (solve,
  observables, refresh), in ``--bands`` pairs of (one bare solve of the same
  matrix, a block of band steps lasting about as long), so both halves of a
  pair see the same load; the split into solve / observables / refresh comes
  from the step's own timings. ``bare / step`` is the speed-up (wall clock;
  the CPU-time ratio is recorded too). The band's cost is checked against the
  bare solve.

Targets are defined at R_s = 600, H = 450 (issue: speed and scale): a free
``incremental`` band step >= 25x a bare solve, a directed ``dag-numba`` band
step >= 15x, a ``scipy`` one-shot <= 1.5x a bare solve, a ``dag-numba``
one-shot >= 5x faster than a bare solve. Runs without R_s = 600 report them as
not assessed. Times are medians; ratios are paired, so a shared machine's load
cancels to first order.
"""

from __future__ import annotations

import json
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
from scipy.sparse import csgraph

from .machine import describe, finish, machine_info, progress, scene_or_error

#: largest R_s the suite accepts (each scene is also checked against the memory)
MAX_SIZE = 100_000

TARGET_SIZE = 600
#: (name, paths, engine, kind, op, limit): kind "step" = bare/step speed-up,
#: "oneshot" = one-shot/bare time ratio
TARGETS = [
    ("free band step with incremental, speed-up over a bare solve", "free", "incremental",
     "step", ">=", 25.0),
    ("directed band step with dag-numba, speed-up over a bare solve", "directed", "dag-numba",
     "step", ">=", 15.0),
    ("scipy one-shot minimal_band / bare solve (free)", "free", "scipy", "oneshot", "<=", 1.5),
    ("dag-numba one-shot, speed-up over a bare solve (directed)", "directed", "dag-numba",
     "oneshot_speedup", ">=", 5.0),
]


def _bare(g):
    return lambda: csgraph.dijkstra(g.csr, directed=True, indices=g.source)


def _med(v):
    return float(np.median(v))


def engines_for_scene(scene, networkx_max: int):
    from shearzone_graph.engines import engines_for

    # the registry's list: a plugin that fails to load or to answer is left out (reported once)
    return [name for name in engines_for(scene)
            if not (name == "networkx" and scene.split_radius > networkx_max)]


def one_shot(scene, engine, fields, repeats):
    """Paired one-shot calls: a bare solve of a field's graph, then ``minimal_band`` calls on
    the field lasting about as long (a block of ``k`` calls, as for the band step)."""
    from shearzone_graph import minimal_band
    from shearzone_graph.graph import RadialCutGraph

    g = RadialCutGraph(scene, fields[0])
    minimal_band(scene, fields[0], engine)          # compile / cache outside the timing
    t = time.perf_counter()
    _bare(g)()
    tb0 = time.perf_counter() - t
    t = time.perf_counter()
    minimal_band(scene, fields[0], engine)
    k = int(max(1, min(50, round(tb0 / max(time.perf_counter() - t, 1e-9)))))
    ts, tb = [], []
    for i in range(repeats):
        u = fields[i % len(fields)]
        g.set_strength(u)
        t = time.perf_counter()
        _bare(g)()
        tb.append(time.perf_counter() - t)
        t = time.perf_counter()
        for _ in range(k):
            minimal_band(scene, u, engine)
        ts.append((time.perf_counter() - t) / k)
    tracemalloc.start()
    try:
        minimal_band(scene, fields[-1], engine)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return {"median_s": _med(ts), "min_s": float(np.min(ts)), "n": repeats,
            "calls_per_block": k, "paired_bare_s": _med(tb),
            "oneshot_over_bare": _med(ts) / _med(tb), "peak_MiB": peak / 2**20}


def band_steps(scene, engine, seed, burn, pairs):
    """Steady-state ``Simulation.step`` against bare solves of the same matrix, paired.

    Each pair is one bare solve, then a block of ``k`` band steps lasting about as long
    (``k`` = bare time / step time, measured once after the burn-in): both halves of a
    pair span the same stretch of wall time, so on a shared machine both see the same
    load, however short one step is (a step much shorter than the scheduler's time
    slice is otherwise hit harder by preemption than a long solve). ``speedup`` is
    ``median(bare) / median(block / k)``; ``cpu_speedup`` is the same with process CPU
    time.
    """
    from shearzone_graph import Simulation

    sim = Simulation(scene, engine=engine, rng=seed)
    t = time.perf_counter()
    sim.step()
    first = time.perf_counter() - t
    for _ in range(burn):
        sim.step()
    g = sim.graph
    bare_fn = _bare(g)
    t = time.perf_counter()
    bare_fn()
    tb0 = time.perf_counter() - t
    t = time.perf_counter()
    for _ in range(3):
        sim.step()
    ts0 = (time.perf_counter() - t) / 3
    k = int(max(1, min(200, round(tb0 / max(ts0, 1e-9)))))
    blocks, bare, cblocks, cbare, single, settled = [], [], [], [], [], []
    before = dict(sim.timings)
    for _ in range(pairs):
        t, c = time.perf_counter(), time.process_time()
        bare_fn()
        bare.append(time.perf_counter() - t)
        cbare.append(time.process_time() - c)
        t, c = time.perf_counter(), time.process_time()
        for _ in range(k):
            t1 = time.perf_counter()
            sim.step()
            single.append(time.perf_counter() - t1)
            if "settled" in getattr(sim.engine, "stats", {}):
                settled.append(sim.engine.stats["settled"])
        blocks.append((time.perf_counter() - t) / k)
        cblocks.append((time.process_time() - c) / k)
    n = pairs * k
    parts = {key: (sim.timings[key] - before[key]) / n for key in ("solve", "observe", "refresh")}
    # exactness: the next band's cost equals the oracle's on the current field
    d = bare_fn()
    nxt = sim.engine.solve(g)
    worst = abs(nxt.cost - d[g.sink]) / max(abs(d[g.sink]), np.finfo(float).tiny)
    tot = sum(parts.values())
    return {"median_s": _med(blocks), "min_s": float(np.min(blocks)),
            "single_step_median_s": _med(single), "n": n, "pairs": pairs,
            "steps_per_block": k, "burn_in": burn, "first_call_s": first,
            "paired_bare_s": _med(bare), "speedup": _med(bare) / _med(blocks),
            "cpu_speedup": _med(cbare) / max(_med(cblocks), 1e-12),
            "solve_s": parts["solve"], "observe_s": parts["observe"],
            "refresh_s": parts["refresh"],
            "shares": {key: v / tot for key, v in parts.items()} if tot > 0 else {},
            "rel_cost_vs_oracle": float(worst),
            "omega_fallback_fraction": float(sim.acc.fallback_fraction),
            # sites recomputed per band by an engine that says (incremental), of n_sites
            "settled_mean": float(np.mean(settled)) if settled else None,
            "n_nodes": int(g.n_nodes)}


def exponents(rows, key, min_size=90):
    """Least-squares ``k`` in ``t ~ n_sites^k`` per (engine, paths) over sizes >= min_size."""
    by = {}
    for r in rows:
        if key in r and r["R_s"] >= min_size:
            by.setdefault((r["engine"], r["paths"]), []).append((r["n_sites"], r[key]))
    out = {}
    for (eng, paths), pts in sorted(by.items()):
        if len(pts) >= 3:
            n, t = np.array(pts).T
            out[f"{eng}/{paths}"] = float(np.polyfit(np.log(n), np.log(t), 1)[0])
    return out


def assess(results, sizes):
    """Each target at R_s = 600 (``met``: True/False), or None when the run lacks that size."""
    out = []
    for name, paths, eng, kind, op, lim in TARGETS:
        r = next((x for x in results if x["R_s"] == TARGET_SIZE and x["paths"] == paths
                  and x["engine"] == eng), None)
        v = None
        if r is not None:
            if kind == "step" and "step" in r:
                v = r["step"]["speedup"]
            elif kind == "oneshot":
                v = r["oneshot"]["oneshot_over_bare"]
            elif kind == "oneshot_speedup":
                v = 1.0 / r["oneshot"]["oneshot_over_bare"]
        met = None if v is None else (v >= lim if op == ">=" else v <= lim)
        out.append({"name": name, "value": v, "target": f"{op} {lim:g}", "met": met,
                    "defined_at": f"R_s = {TARGET_SIZE}, H = {round(0.75 * TARGET_SIZE)}"})
    return out


def build_parser(prog: str | None = None):
    """The engines suite's parser (``python -m benchmarks [engines]``)."""
    from shearzone_graph.cli.kit import Parser, float_between, int_at_least, tool_prog
    from shearzone_graph.engines import registered

    ap = Parser(prog=prog or tool_prog("python -m benchmarks"),
                description=__doc__.split("\n\n")[0] + " Subcommands: scale, run, replicas "
                "(PROG SUBCOMMAND --help).")
    ap.add_argument("--sizes", type=int_at_least(4, MAX_SIZE), nargs="+", metavar="R_S",
                    default=[30, 90, 150, 300, 600], help="split radii (H = 0.75 R_s)")
    ap.add_argument("--alpha", type=float_between(0.0, 1.0), default=0.5,
                    help="disorder in [0, 1] (default 0.5)")
    ap.add_argument("--repeats", type=int_at_least(1), default=5, metavar="N",
                    help="one-shot calls per engine")
    ap.add_argument("--burn", type=int_at_least(0), default=64, metavar="N",
                    help="bands before the timed steps")
    ap.add_argument("--bands", type=int_at_least(1), default=15, metavar="N",
                    help="timed pairs per engine: a bare solve, then a block of band steps "
                    "lasting about as long")
    ap.add_argument("--engines", nargs="+", default=None, choices=registered(), metavar="NAME",
                    help=f"default: every engine that serves the scene; of {', '.join(registered())}")
    ap.add_argument("--networkx-max", type=int_at_least(0), default=90, metavar="R_S",
                    help="largest R_s for networkx")
    ap.add_argument("--seed", type=int_at_least(0), default=1, metavar="N")
    ap.add_argument("--paths", nargs="+", default=["free", "directed"],
                    choices=["free", "directed"])
    ap.add_argument("--out", default=None, metavar="DIR",
                    help="folder for bench_engines.json (checked before any work)")
    ap.add_argument("--markdown", default=None, metavar="FILE.md",
                    help="also write markdown tables")
    ap.add_argument("--quick", action="store_true", help="smoke run: R_s 20 40, few repeats")
    return ap


def run(args, prog: str, argv) -> int:
    """Run the suite with parsed ``args``; ``argv`` is recorded as the command."""
    from shearzone_graph import strength_field
    from shearzone_graph.cli.kit import writable_file, writable_folder

    if args.quick:
        args.sizes, args.repeats, args.burn, args.bands = [20, 40], 2, 3, 3
    out = writable_folder(args.out, "--out") if args.out is not None else None
    md = writable_file(args.markdown, "--markdown", (".md",)) if args.markdown else None
    scenes = [(R, paths, scene_or_error("--sizes", split_radius=R,
                                        fill_height=max(1, round(0.75 * R)),
                                        disorder=args.alpha, paths=paths))
              for R in args.sizes for paths in args.paths]
    info = machine_info()
    print(f"machine: {describe(info)}", flush=True)
    results = []
    print(f"{'R_s':>5} {'paths':>8} {'engine':<12} {'bare ms':>9} {'one-shot ms':>11} "
          f"{'1shot/bare':>10} {'step ms':>9} {'bare/step':>9} {'(cpu)':>7}  "
          "solve/observe/refresh shares")
    for i, (R, paths, scene) in enumerate(scenes, 1):
        H = scene.fill_height
        fields = [strength_field(scene, args.seed + i) for i in range(3)]
        for eng in engines_for_scene(scene, args.networkx_max):
            if args.engines and eng not in args.engines:
                continue
            progress(prog, f"scene {i} of {len(scenes)} (R_s = {R}, {paths}): {eng}")
            r = {"R_s": R, "H": H, "paths": paths, "engine": eng, "alpha": args.alpha,
                 "n_sites": scene.n_sites}
            r["oneshot"] = one_shot(scene, eng, fields, 1 if eng == "networkx"
                                    else args.repeats)
            r["oneshot_s"] = r["oneshot"]["median_s"]
            r["bare_s"] = r["oneshot"]["paired_bare_s"]
            if eng != "networkx":
                r["step"] = band_steps(scene, eng, args.seed, args.burn, args.bands)
                r["step_s"] = r["step"]["median_s"]
            results.append(r)
            st = r.get("step")
            sh = st["shares"] if st else {}
            print(f"{R:>5} {paths:>8} {eng:<12} {1e3 * r['bare_s']:>9.2f} "
                  f"{1e3 * r['oneshot_s']:>11.2f} {r['oneshot']['oneshot_over_bare']:>10.2f} "
                  + (f"{1e3 * st['median_s']:>9.2f} {st['speedup']:>9.2f} "
                     f"{st['cpu_speedup']:>7.2f}  "
                     f"{sh.get('solve', 0):.2f}/{sh.get('observe', 0):.2f}/"
                     f"{sh.get('refresh', 0):.2f}" if st else f"{'-':>9} {'-':>9}"),
                  flush=True)
    summary = {"targets": assess(results, args.sizes),
               "exponents": {"step": exponents(results, "step_s"),
                             "oneshot": exponents(results, "oneshot_s"),
                             "bare": exponents(results, "bare_s")}}
    finish(info)
    print_summary(summary, args.sizes)
    doc = {"command": " ".join([prog] + list(argv or [])), "machine": info,
           "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()},
           "results": results, "summary": summary}
    if out is not None:
        path = out / "bench_engines.json"
        path.write_text(json.dumps(doc, indent=1, default=float))
        print(f"wrote {path}")
    if md is not None:
        md.write_text(markdown(doc))
        print(f"wrote {md}")
    return 0


def main_engines(argv=None, prog: str | None = None) -> int:
    """``python -m benchmarks engines ARGV`` (kept for callers of the former entry point)."""
    from . import main

    return main(["engines", *(argv or [])], prog=prog)


def print_summary(summary, sizes):
    print(f"\ntargets (defined at R_s = {TARGET_SIZE}, H = {round(0.75 * TARGET_SIZE)}):")
    for t in summary["targets"]:
        if t["met"] is None:
            why = (f"this run has no R_s = {TARGET_SIZE}; sizes {' '.join(map(str, sizes))}"
                   if TARGET_SIZE not in sizes else "this run did not measure it")
            print(f"  {t['name']:<64s} not assessed ({why})")
        else:
            print(f"  {t['name']:<64s} {t['value']:8.2f}  target {t['target']:<7s} "
                  f"{'met' if t['met'] else 'NOT met'}")
    if not any(summary["exponents"].values()):
        print(f"growth exponents: not fitted (they need 3 sizes with R_s >= 90; this run has "
              f"{' '.join(map(str, sizes))})")
        return
    print("growth exponents k in t ~ n_sites^k (sizes R_s >= 90):")
    for kind, ex in summary["exponents"].items():
        for k, v in ex.items():
            print(f"  {kind:<8s} {k:<24s} k = {v:.2f}")


def markdown(doc) -> str:
    """The run as markdown tables (docs/speed.md quotes them)."""
    res, m = doc["results"], doc["machine"]
    out = [(f"Generated by `{doc['command']}` on {describe(m)}; load at the end "
           f"{'/'.join(f'{x:.2f}' for x in m['load_average_end'])}. Medians; ratios paired.\n")]
    for paths in ("free", "directed"):
        sub = [r for r in res if r["paths"] == paths]
        if not sub:
            continue
        out.append(f"\n#### {paths} paths: band step (`Simulation.step`) and one-shot "
                   "(`minimal_band`), H = 0.75 R_s\n")
        out.append("| R_s | engine | bare solve (ms) | band step (ms) | bare / step | solve | "
                   "observables | refresh | one-shot (ms) | one-shot / bare |")
        out.append("|---|---|---|---|---|---|---|---|---|---|")
        for r in sub:
            st = r.get("step")
            if st:
                sh = st["shares"]
                cells = (f"{1e3 * st['median_s']:.2f} | {st['speedup']:.1f} | "
                         f"{1e3 * st['solve_s']:.2f} ({100 * sh['solve']:.0f}%) | "
                         f"{1e3 * st['observe_s']:.2f} ({100 * sh['observe']:.0f}%) | "
                         f"{1e3 * st['refresh_s']:.2f} ({100 * sh['refresh']:.0f}%)")
            else:
                cells = "- | - | - | - | -"
            out.append(f"| {r['R_s']} | {r['engine']} | {1e3 * r['bare_s']:.2f} | {cells} | "
                       f"{1e3 * r['oneshot_s']:.2f} | {r['oneshot']['oneshot_over_bare']:.2f} |")
    out.append(f"\n#### Targets (defined at R_s = {TARGET_SIZE}, H = "
               f"{round(0.75 * TARGET_SIZE)})\n")
    out.append("| target | measured | required | met |")
    out.append("|---|---|---|---|")
    for t in doc["summary"]["targets"]:
        v = "-" if t["value"] is None else f"{t['value']:.2f}"
        met = "not assessed" if t["met"] is None else ("yes" if t["met"] else "**no**")
        out.append(f"| {t['name']} | {v} | {t['target']} | {met} |")
    ex = doc["summary"]["exponents"]
    if not any(ex.values()):
        out.append("\nGrowth exponents: not fitted (they need 3 sizes with R_s >= 90).")
        return "\n".join(out) + "\n"
    out.append("\n#### Growth exponents: t ~ n_sites^k (R_s >= 90)\n")
    out.append("| engine / paths | band step | one-shot | bare solve (paired with it) |")
    out.append("|---|---|---|---|")
    for k in sorted(set(ex["step"]) | set(ex["oneshot"])):
        cells = [f"{ex[kind][k]:.2f}" if k in ex[kind] else "-" for kind in ("step", "oneshot",
                                                                             "bare")]
        out.append(f"| {k} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


if __name__ == "__main__":   # pragma: no cover
    sys.exit(main_engines(sys.argv[1:]))
