"""A long run: ``python -m benchmarks run --split-radius 1200 --fill-height 900 --bands 10000``.

One run of the dynamics with the fastest engine (``auto``), timed end to end
(set-up, bands and analysis), with its peak memory, each part's share and the
fitted zone.
"""

from __future__ import annotations

import json
import time

from .machine import add_scene, finish, progress, start
from .scale import _rss_mib


def build_parser(prog: str | None = None):
    """The parser of ``python -m benchmarks run``."""
    from shearzone_graph.cli.kit import Parser, int_at_least, tool_prog
    from shearzone_graph.engines import registered

    ap = Parser(prog=prog or tool_prog("python -m benchmarks run"),
                description=__doc__.split("\n\n")[1])
    add_scene(ap, split_radius=1200, fill_height=900)
    ap.add_argument("--bands", type=int_at_least(1), default=10_000, metavar="N")
    ap.add_argument("--engine", default="auto", choices=["auto", *registered()], metavar="NAME",
                    help=f"auto (default) or one of {', '.join(registered())}")
    ap.add_argument("--seed", type=int_at_least(0), default=2007, metavar="N")
    ap.add_argument("--out", default=None, metavar="DIR",
                    help="folder for bench_run.json (checked before any work)")
    return ap


def run(args, prog: str, argv) -> int:
    """Run the dynamics once and time it; ``argv`` is recorded as the command."""
    from shearzone_graph import Simulation
    from shearzone_graph.sizing import estimate

    out, scene, info = start(args)
    t0 = time.perf_counter()
    sim = Simulation(scene, engine=args.engine, rng=args.seed)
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
        progress(prog, f"{done} of {args.bands} bands")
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
    finish(info)
    if out is not None:
        (out / "bench_run.json").write_text(json.dumps(doc, indent=1, default=float))
        print(f"wrote {out / 'bench_run.json'}")
    return 0
