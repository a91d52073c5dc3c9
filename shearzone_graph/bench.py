"""Time every band engine on the same scenes, in one process; print a table and write JSON.

Usage::

    shearzone bench                                 # R_s = 30 90 150 300 600
    shearzone bench --sizes 30 90 --out results/bench
    shearzone bench --quick                         # a smoke run (CI)

Scenes: ``H = 0.75 R_s``, stencil 8, midpoint rule, ``alpha`` (default 0.5),
once with free and once with directed paths. Rows:

* ``bare``: ``scipy.sparse.csgraph.dijkstra`` on the graph's CSR from the
  source, nothing else (``bare+pred`` also returns predecessors). Ratios use
  the faster of the two.
* ``scipy`` (the oracle engine), ``networkx`` (small sizes only), ``dag``
  (numpy sweep, directed only), ``dag-numba`` (directed only).
* ``incremental``: ``full`` = a first solve (cost-to-go from scratch);
  ``step`` = one full band step in steady state: refresh the band sites and
  their 4-neighbours (``graph.update`` + ``notify``) and solve the next band,
  timed per band after a burn-in; ``solve`` = the solve part of the step.
  Each timed step is followed by a bare solve of the same matrix: its cost
  checks the band against the oracle, and its time gives the *paired* ratio
  (same machine load as the step; the robust number on a shared machine).
* ``skimage-mcp``: scikit-image's ``MCP_Geometric`` (free scenes only; its
  step cost ``(c_i + c_j)/2 * dl`` is our midpoint rule): cost array, start at
  the split point, ends at the targets, stopping at the first end reached
  (with non-negative costs the cheapest unconstrained end equals the
  absorbing-target optimum). Its cost is compared with the oracle's.

* ``update``: ``graph.update`` of an nn refresh of the band (weights rewritten
  in place), against a solve.
* ``oracle step``: a whole band step of the dynamics with the ``scipy`` engine
  (solve, observables, refresh; :class:`~shearzone_graph.Simulation`), and
  its refresh + observables share.
* ``peak_MiB``: peak of Python-visible allocations (tracemalloc) during one solve.

The summary prints each ratio next to its target, the fitted growth exponent
``t ~ n_nodes^k`` per engine, and bands per second. Times are medians over
repeats (``min`` also recorded). The machine may be shared: compare ratios
measured in the same run, not absolute times across runs.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np
from scipy.sparse import csgraph

from .dynamics import Simulation, refresh_sites
from .engines.dag import DagEngine
from .engines.networkx_engine import NetworkxEngine
from .engines.scipy_engine import ScipyEngine
from .graph import RadialCutGraph
from .band import path_cost
from .scene import Scene
from .strength import strength_field


def peak_mib(f):
    """Peak traced allocation (MiB) while running ``f`` once."""
    import tracemalloc

    tracemalloc.start()
    try:
        f()
        return tracemalloc.get_traced_memory()[1] / 2 ** 20
    finally:
        tracemalloc.stop()


def oracle_step(scene, seed, bands):
    """Median band step of the dynamics with the scipy engine, and its split."""
    sim = Simulation(scene, engine="scipy", seed=seed)
    sim.run(3, progress=False)
    t0 = dict(sim.timings)
    steps, bare = [], []
    g = sim.graph
    for _ in range(bands):
        t = time.perf_counter()
        sim.step()
        steps.append(time.perf_counter() - t)
        # paired: a bare solve of the same matrix under the same machine load
        t = time.perf_counter()
        csgraph.dijkstra(g.csr, directed=True, indices=g.source)
        bare.append(time.perf_counter() - t)
    d = {k: (sim.timings[k] - t0[k]) / bands for k in sim.timings}
    return {"median_s": float(np.median(steps)), "min_s": float(np.min(steps)), "n": bands,
            "paired_step_over_bare": float(np.median(steps) / np.median(bare)),
            "solve_s": d["solve"], "refresh_s": d["refresh"], "observe_s": d["observe"],
            "overhead_fraction": (d["refresh"] + d["observe"]) / d["solve"]}


def timeit(f, repeats):
    ts, out = [], None
    for _ in range(repeats):
        t = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t)
    return out, {"median_s": float(np.median(ts)), "min_s": float(np.min(ts)), "n": repeats}


def timeit_paired(f, bare, repeats):
    """Time ``f`` and a bare solve alternately (same machine load); ratio of medians."""
    ts, tb, out = [], [], None
    for _ in range(repeats):
        t = time.perf_counter()
        bare()
        tb.append(time.perf_counter() - t)
        t = time.perf_counter()
        out = f()
        ts.append(time.perf_counter() - t)
    return out, {"median_s": float(np.median(ts)), "min_s": float(np.min(ts)), "n": repeats,
                 "paired_ratio": float(np.median(tb) / np.median(ts))}


def nn_nodes(scene, band):
    """Band sites and their 4-neighbours (the nn refresh), as node numbers."""
    return refresh_sites(scene.replace(refresh="nn"), band.sites)


def rel(a, b):
    return abs(a - b) / max(abs(b), np.finfo(float).tiny)


def bench_incremental(scene, seed, burn, bands):
    """Steady-state band steps of the incremental engine, each band checked against the oracle."""
    from shearzone_graph.engines.incremental import IncrementalEngine

    rng = np.random.default_rng(seed)
    g = RadialCutGraph(scene, strength_field(scene, rng))
    eng = IncrementalEngine()
    u_max = scene.u_max().ravel()
    a = scene.disorder
    t = time.perf_counter()
    band = eng.solve(g)
    full = time.perf_counter() - t
    steps, solves, settled, invalid, bare, worst = [], [], [], [], [], 0.0
    for i in range(burn + bands):
        t0 = time.perf_counter()
        nodes = nn_nodes(scene, band)
        vals = u_max[nodes] * (a + (1 - a) * rng.random(nodes.size))
        eng.notify(g.update(nodes, vals))
        t1 = time.perf_counter()
        band = eng.solve(g)
        t2 = time.perf_counter()
        if i >= burn:
            steps.append(t2 - t0)
            solves.append(t2 - t1)
            settled.append(eng.stats["settled"] / eng.stats["n_nodes"])
            invalid.append(eng.stats["invalidated"] / eng.stats["n_nodes"])
            # paired: a bare solve of the same matrix right after each step, under the
            # same machine load; its distance to the sink is the oracle's cost
            t3 = time.perf_counter()
            dist = csgraph.dijkstra(g.csr, directed=True, indices=g.source)
            bare.append(time.perf_counter() - t3)
            worst = max(worst, rel(band.cost, dist[g.sink]))
    # a fresh full solve with compiled kernels, on the final field
    eng2 = IncrementalEngine()
    eng2.solve(g)
    _, full_t = timeit(lambda: (setattr(eng2, "_graph", None), eng2.solve(g)), 3)
    st = lambda v: {"median_s": float(np.median(v)), "min_s": float(np.min(v)), "n": len(v)}  # noqa
    return {
        "step": st(steps), "solve": st(solves), "full": full_t, "first_call_s": full,
        "paired_bare": st(bare),
        "paired_step_ratio": float(np.median(bare) / np.median(steps)),
        "paired_solve_ratio": float(np.median(bare) / np.median(solves)),
        "settled_fraction_mean": float(np.mean(settled)),
        "settled_fraction_median": float(np.median(settled)),
        "invalidated_fraction_mean": float(np.mean(invalid)),
        "worst_rel_cost_vs_oracle": worst, "bands": bands, "burn_in": burn,
    }


def bench_mcp(scene, u, repeats):
    try:
        from skimage.graph import MCP_Geometric
    except ImportError:
        return None
    targets = np.argwhere(scene.target_mask())
    src = [tuple(scene.source)]

    def run():
        m = MCP_Geometric(u, fully_connected=True)
        cum, _ = m.find_costs(src, ends=[tuple(t) for t in targets], find_all_ends=False)
        tc = cum[targets[:, 0], targets[:, 1]]
        k = int(np.argmin(tc))
        path = m.traceback(tuple(targets[k]))
        return float(tc[k]), path

    (cost, path), t = timeit(run, repeats)
    return cost, path, t


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[30, 90, 150, 300, 600])
    ap.add_argument("--alpha", type=float, nargs="+", default=[0.5],
                    help="disorder value(s); each gives its own set of rows")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--burn", type=int, default=50, help="bands before timing incremental steps")
    ap.add_argument("--bands", type=int, default=50, help="timed incremental band steps")
    ap.add_argument("--networkx-max", type=int, default=90, help="largest R_s for networkx")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None, help="directory for bench_engines.json")
    ap.add_argument("--quick", action="store_true", help="smoke run: R_s 20 40, few repeats")
    ap.add_argument("--markdown", type=Path, default=None,
                    help="also write the tables as markdown (docs/speed.md is made this way)")
    args = ap.parse_args(argv)
    if args.quick:
        args.sizes, args.repeats, args.burn, args.bands = [20, 40], 2, 3, 3

    try:
        import numba  # noqa: F401
        from shearzone_graph.engines.dag_numba import NumbaDagEngine
        have_numba = True
    except ImportError:
        have_numba = False
        print("numba not installed: incremental and dag-numba skipped", file=sys.stderr)

    rows, ratios = [], []
    if have_numba:   # compile (or load) the kernels outside the timings
        s = Scene(split_radius=4, fill_height=3)
        bench_incremental(s, 0, 1, 1)
        sd = s.replace(paths="directed")
        NumbaDagEngine().solve(RadialCutGraph(sd, strength_field(sd, 0)))

    def row(**kw):
        rows.append(kw)
        t = kw.get("median_s")
        print(f"{kw['alpha']:>5} {kw['R_s']:>5} {kw['paths']:>8} {kw['engine']:<20} "
              f"{1e3 * t:>11.3f} ms  {kw.get('note', '')}", flush=True)

    print(f"{'alpha':>5} {'R_s':>5} {'paths':>8} {'engine':<20} {'median':>14}")
    for alpha, R, paths in [(a, R, p) for a in args.alpha for R in args.sizes
                            for p in ("free", "directed")]:
        H = max(1, round(0.75 * R))
        scene = Scene(split_radius=R, fill_height=H, disorder=alpha, paths=paths)
        u = strength_field(scene, args.seed)
        g = RadialCutGraph(scene, u)
        base = dict(alpha=alpha, R_s=R, H=H, paths=paths, n_nodes=g.n_nodes,
                    n_arcs=g.n_arcs)
        ref, t = timeit(lambda: ScipyEngine().solve(g), args.repeats)
        ref_t = t["median_s"]
        want = ref.cost
        _, tb = timeit(lambda: csgraph.dijkstra(g.csr, directed=True, indices=g.source),
                       args.repeats)
        row(**base, engine="bare", **tb)
        _, tbp = timeit(lambda: csgraph.dijkstra(g.csr, directed=True, indices=g.source,
                                                 return_predecessors=True), args.repeats)
        row(**base, engine="bare+pred", **tbp)
        bare = min(tb["median_s"], tbp["median_s"])
        bare_f = lambda: csgraph.dijkstra(g.csr, directed=True, indices=g.source)  # noqa
        mem = peak_mib(lambda: ScipyEngine().solve(g))
        row(**base, engine="scipy", **t, cost=want, peak_MiB=mem)
        r = {"alpha": alpha, "R_s": R, "H": H, "paths": paths, "n_nodes": g.n_nodes,
             "bare_s": bare, "scipy": bare / t["median_s"], "scipy_s": t["median_s"],
             "scipy_peak_MiB": mem}
        nodes = nn_nodes(scene, ref)
        vals = g.strength.ravel()[nodes].copy()
        _, tu = timeit(lambda: g.update(nodes, vals), args.repeats)
        row(**base, engine="update", **tu,
            note=f"{100 * tu['median_s'] / t['median_s']:.2f}% of a scipy solve")
        r["update_fraction"] = tu["median_s"] / t["median_s"]
        st = oracle_step(scene, args.seed, max(args.bands // 5, 3))
        row(**base, engine="oracle step", **st,
            note=f"refresh+observables = {100 * st['overhead_fraction']:.1f}% of the solve")
        r["oracle step (bare/step)"] = bare / st["median_s"]
        r["oracle_step_over_bare"] = st["paired_step_over_bare"]
        r["oracle_overhead_fraction"] = st["overhead_fraction"]
        r["bands_per_s scipy"] = 1 / st["median_s"]
        if R <= args.networkx_max:
            g.to_networkx()   # build the DiGraph view outside the timing
            b, t = timeit(lambda: NetworkxEngine().solve(g), 1)
            row(**base, engine="networkx", **t, cost=b.cost, rel_cost=rel(b.cost, want))
            r["networkx"] = bare / t["median_s"]
        if paths == "directed":
            eng = DagEngine()
            b, t = timeit_paired(lambda: eng.solve(g), bare_f, args.repeats)
            row(**base, engine="dag", **t, cost=b.cost, rel_cost=rel(b.cost, want),
                peak_MiB=peak_mib(lambda: eng.solve(g)))
            r["dag"] = bare / t["median_s"]
            r["dag_s"] = t["median_s"]
            r["dag (paired)"] = t["paired_ratio"]
            # paired with the scipy engine itself: the target compares these two
            _, tp = timeit_paired(lambda: eng.solve(g), lambda: ScipyEngine().solve(g),
                                  args.repeats)
            r["dag_over_scipy"] = tp["paired_ratio"]
            if have_numba:
                eng = NumbaDagEngine()
                b, t = timeit_paired(lambda: eng.solve(g), bare_f, args.repeats)
                row(**base, engine="dag-numba", **t, cost=b.cost, rel_cost=rel(b.cost, want))
                r["dag-numba"] = bare / t["median_s"]
                r["dag-numba (paired)"] = t["paired_ratio"]
        if have_numba:
            inc = bench_incremental(scene, args.seed, args.burn, args.bands)
            note = (f"recomputed {100 * inc['settled_fraction_mean']:.1f}% of nodes/band, "
                    f"worst rel cost {inc['worst_rel_cost_vs_oracle']:.1e}")
            row(**base, engine="incremental full", **inc["full"])
            row(**base, engine="incremental solve", **inc["solve"])
            row(**base, engine="incremental step", **inc["step"], note=note,
                **{k: v for k, v in inc.items() if k not in ("step", "solve", "full")})
            r["incremental step"] = bare / inc["step"]["median_s"]
            r["incremental solve"] = bare / inc["solve"]["median_s"]
            r["incremental full"] = bare / inc["full"]["median_s"]
            r["incremental step (paired)"] = inc["paired_step_ratio"]
            r["incremental solve (paired)"] = inc["paired_solve_ratio"]
            r["recomputed_fraction"] = inc["settled_fraction_mean"]
            r["bands_per_s incremental"] = 1 / inc["step"]["median_s"]
        if paths == "free":
            m = bench_mcp(scene, u, args.repeats)
            if m is not None:
                cost, path, t = m
                resum = path_cost(scene, u, np.asarray(path))
                row(**base, engine="skimage-mcp", **t, cost=cost, rel_cost=rel(cost, want),
                    rel_cost_resummed=rel(resum, cost),
                    note=f"cost vs oracle: rel {rel(cost, want):.1e}; own path "
                         f"re-summed by our midpoint rule: rel {rel(resum, cost):.1e}")
                r["skimage-mcp"] = bare / t["median_s"]
                r["skimage_rel_cost"] = rel(cost, want)
        ratios.append(r)

    print("\nspeed-up over a bare csgraph.dijkstra solve of the same matrix (higher is faster):")
    keys = ["scipy", "networkx", "dag", "dag-numba", "dag-numba (paired)", "incremental full",
            "incremental solve",
            "incremental step", "incremental step (paired)", "skimage-mcp"]
    print(f"{'alpha':>5} {'R_s':>5} {'paths':>8} " + " ".join(f"{k[:17]:>17}" for k in keys))
    for r in ratios:
        cells = [f"{r[k]:>17.2f}" if k in r else f"{'-':>17}" for k in keys]
        print(f"{r['alpha']:>5} {r['R_s']:>5} {r['paths']:>8} " + " ".join(cells))

    summary = targets_summary(rows, ratios)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        meta = {"python": platform.python_version(), "machine": platform.machine(),
                "cpus": os.cpu_count(), "alphas": args.alpha, "burn_in": args.burn,
                "timed_bands": args.bands, "stencil": 8,
                "cost_rule": "midpoint", "repeats": args.repeats, "seed": args.seed,
                "numpy": np.__version__}
        try:
            import scipy
            meta["scipy"] = scipy.__version__
            import numba
            meta["numba"] = numba.__version__
        except ImportError:
            pass
        path = args.out / "bench_engines.json"
        path.write_text(json.dumps({"meta": meta, "rows": rows, "ratios": ratios,
                                    "summary": summary}, indent=1, default=float))
        print(f"\nwrote {path}")
    if args.markdown:
        args.markdown.write_text(markdown(rows, ratios, summary, argv))
        print(f"wrote {args.markdown}")


def markdown(rows, ratios, summary, argv) -> str:
    """The benchmark as markdown tables: times, ratios, targets, exponents, bands per second."""
    cmd = "shearzone bench " + " ".join(argv or [])
    out = [f"Generated by `{cmd.strip()}` (one process, one run; medians).\n"]
    engines = []
    for r in rows:
        if r["engine"] not in engines:
            engines.append(r["engine"])
    for paths in ("free", "directed"):
        sub = [r for r in rows if r["paths"] == paths]
        sizes = sorted({r["R_s"] for r in sub})
        out.append(f"\n### {paths} paths: time per call (ms), H = 0.75 R_s, stencil 8, midpoint\n")
        out.append("| engine | " + " | ".join(f"R_s={R}" for R in sizes) + " |")
        out.append("|---|" + "---|" * len(sizes))
        for e in engines:
            cells = []
            for R in sizes:
                c = [r for r in sub if r["R_s"] == R and r["engine"] == e]
                cells.append(f"{1e3 * c[0]['median_s']:.3f}" if c else "-")
            if any(x != "-" for x in cells):
                out.append(f"| {e} | " + " | ".join(cells) + " |")
    keys = ["scipy", "dag", "dag-numba (paired)", "incremental solve (paired)",
            "incremental step (paired)", "skimage-mcp", "networkx"]
    out.append("\n### Speed-up over a bare `csgraph.dijkstra` solve of the same matrix\n")
    out.append("| alpha | R_s | paths | " + " | ".join(keys) + " | recomputed nodes/band |")
    out.append("|---|---|---|" + "---|" * (len(keys) + 1))
    for r in ratios:
        cells = [f"{r[k]:.2f}" if k in r else "-" for k in keys]
        rf = f"{100 * r['recomputed_fraction']:.1f}%" if "recomputed_fraction" in r else "-"
        out.append(f"| {r['alpha']} | {r['R_s']} | {r['paths']} | " + " | ".join(cells) + f" | {rf} |")
    out.append("\n### Band step of the dynamics with the oracle (scipy)\n")
    out.append("| R_s | paths | step (ms) | step / bare solve | (refresh + observables) / solve | update / solve | bands/s (scipy) | bands/s (incremental) | peak MiB (scipy solve) |")
    out.append("|---|---|---|---|---|---|---|---|---|")
    for r in ratios:
        bi = r.get("bands_per_s incremental")
        out.append(f"| {r['R_s']} | {r['paths']} | {1e3 / r['bands_per_s scipy']:.2f} | "
                   f"{r['oracle_step_over_bare']:.2f} | {r['oracle_overhead_fraction']:.3f} | "
                   f"{r['update_fraction']:.4f} | {r['bands_per_s scipy']:.0f} | "
                   f"{bi:.0f} | {r['scipy_peak_MiB']:.1f} |" if bi else
                   f"| {r['R_s']} | {r['paths']} | {1e3 / r['bands_per_s scipy']:.2f} | "
                   f"{r['oracle_step_over_bare']:.2f} | {r['oracle_overhead_fraction']:.3f} | "
                   f"{r['update_fraction']:.4f} | {r['bands_per_s scipy']:.0f} | - | "
                   f"{r['scipy_peak_MiB']:.1f} |")
    out.append("\n### Targets (largest size in the run)\n")
    out.append("| target | measured | required | met |")
    out.append("|---|---|---|---|")
    for t in summary["targets"]:
        out.append(f"| {t['name']} | {t['value']:.3f} | {t['target']} | "
                   f"{'yes' if t['met'] else ('n/a' if t['met'] is None else '**no**')} |")
    out.append("\n### Growth of the time with the lattice: t ~ n_nodes^k\n")
    out.append("| engine / paths / alpha | k |")
    out.append("|---|---|")
    for k, v in summary["exponents"].items():
        out.append(f"| {k} | {v:.2f} |")
    return "\n".join(out) + "\n"


def targets_summary(rows, ratios):
    """Print each target next to the ratio measured at the largest size, and growth exponents."""
    out = {"targets": [], "exponents": {}}
    big = max(r["R_s"] for r in ratios)
    def at(paths):
        c = [r for r in ratios if r["R_s"] == big and r["paths"] == paths]
        return c[0] if c else {}
    fr, di = at("free"), at("directed")
    checks = [
        ("scipy engine solve / bare dijkstra (free)", 1 / fr.get("scipy", np.nan), "<= 1.2"),
        ("update after nn refresh / scipy solve (free)", fr.get("update_fraction", np.nan), "< 0.10"),
        ("numpy dag speed-up over the scipy engine (directed, paired)",
         di.get("dag_over_scipy", np.nan), ">= 2.5"),
        ("refresh + observables / scipy solve (free)", fr.get("oracle_overhead_fraction", np.nan),
         "< 0.25"),
        ("oracle band step / bare dijkstra (free, paired)", fr.get("oracle_step_over_bare", np.nan),
         "<= 1.3"),
        ("incremental step speed-up over bare (free, paired)",
         fr.get("incremental step (paired)", np.nan), ">= 5"),
        ("fastest directed engine over bare (paired)",
         max(di.get("dag-numba (paired)", np.nan), di.get("incremental step (paired)", np.nan)), ">= 8"),
    ]
    print(f"\ntargets at R_s = {big}:")
    for name, v, tgt in checks:
        op, lim = tgt.split()
        lim = float(lim)
        ok = {"<=": v <= lim, "<": v < lim, ">=": v >= lim}[op] if np.isfinite(v) else None
        print(f"  {name:<55s} {v:8.3f}  target {tgt:<7s} {'met' if ok else ('n/a' if ok is None else 'NOT met')}")
        out["targets"].append({"name": name, "value": v, "target": tgt, "met": ok, "R_s": big})
    print("growth exponent k in t ~ n_nodes^k (least squares over sizes):")
    by = {}
    for rw in rows:
        by.setdefault((rw["engine"], rw["paths"], rw["alpha"]), []).append((rw["n_nodes"], rw["median_s"]))
    for (eng, paths, alpha), pts in sorted(by.items()):
        if len(pts) >= 3:
            n, t = np.array(pts).T
            k = float(np.polyfit(np.log(n), np.log(t), 1)[0])
            out["exponents"][f"{eng}/{paths}/alpha={alpha}"] = k
            print(f"  {eng:<20s} {paths:<9s} alpha={alpha:<5} k = {k:.2f}")
    return out


if __name__ == "__main__":
    main()
