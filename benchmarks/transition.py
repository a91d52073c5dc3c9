"""The Fig. 5 scene: the band step at the open/closed transition, against a bare solve.

``python -m benchmarks transition --sizes 600 1200 [--baseline COMMIT]``. Scenes:
``alpha = 0``, ``H = round(0.733 R_s)``, free paths, stencil 8, midpoint rule.
Per size, in one process:

* ``transient``: the mean ``Simulation.step`` over the first ``--burn`` bands of a
  fresh field (the first band, a full solve, apart);
* ``steady``: then ``--pairs`` pairs of (one bare ``scipy.sparse.csgraph.dijkstra``
  from the split point, with predecessors, and a block of band steps lasting about
  as long); ``bare / step`` is the ratio of the medians. Each step's band is
  checked against the oracle's (sites and cost) on every ``--check-every``-th band.

With ``--baseline COMMIT`` the same runs are made, alternately and with the same
seed, by the incremental engine and band rule of that commit (their two modules
taken from git into a temporary folder), so the speed-up of the current code over
it is measured in the same process on the same load; every band of the two runs
is compared (sites and cost). Medians; the machine line names the CPU.
"""

from __future__ import annotations

import importlib.util
import json
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from .machine import describe, finish, machine_info, progress, scene_or_error

ROOT = Path(__file__).resolve().parents[1]
FILL_RATIO = 0.733
TARGET = 25.0
#: Bands of the current code timed part by part, after the paired blocks.
PHASE_BANDS = 60


def build_parser(prog: str | None = None):
    from shearzone_graph.cli.kit import Parser, float_between, int_at_least, tool_prog

    ap = Parser(prog=prog or tool_prog("python -m benchmarks transition"),
                description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", type=int_at_least(4, 100_000), nargs="+", metavar="R_S",
                    default=[600, 1200])
    ap.add_argument("--fill-ratio", type=float_between(0.01, 10.0), default=FILL_RATIO,
                    metavar="H/R_S")
    ap.add_argument("--burn", type=int_at_least(1), default=300, metavar="N",
                    help="bands before the steady-state pairs (timed as the transient)")
    ap.add_argument("--pairs", type=int_at_least(1), default=10, metavar="N")
    ap.add_argument("--check-every", type=int_at_least(1), default=25, metavar="N",
                    help="bands between checks against the oracle")
    ap.add_argument("--lower-bound", type=int_at_least(0), default=0, metavar="N",
                    help="then N bands counting the nodes the repair settles against the "
                    "nodes whose cost-to-go changes (two full scipy solves each)")
    ap.add_argument("--seed", type=int_at_least(0), default=1, metavar="N")
    ap.add_argument("--baseline", default=None, metavar="COMMIT", type=_commit,
                    help="also run that commit's incremental engine, alternately")
    ap.add_argument("--out", default=None, metavar="DIR",
                    help="folder for bench_transition.json (checked before any work)")
    return ap


def _commit(text: str) -> str:
    """An argparse ``type=``: a commit (``validation.schema.check_commit``): 7-40 hex digits
    or a branch or tag name, never an option of git nor a path out of the temporary folder."""
    import argparse

    from validation.schema import SchemaError, check_commit

    try:
        return check_commit(text, "COMMIT")
    except SchemaError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def baseline_engine(commit: str, folder: Path):
    """An engine instance built from ``commit``'s incremental engine and band rule.

    The modules (and the kernels' module, where the commit has one) are written into
    ``folder`` (importable names of their own,
    relative imports pointing at the current package for everything else), so
    their compiled kernels are cached there and nothing in the package changes.
    """
    from shearzone_graph.cli.kit import InputError
    from shearzone_graph.engines.base import Engine
    from validation.schema import git_show

    mods = {}
    for name in ("canonical", "incremental_kernels", "incremental"):
        # checked, and after --end-of-options: neither part reaches git as an option
        got = git_show(ROOT, commit, f"shearzone_graph/engines/{name}.py")
        if got is None and name == "incremental_kernels":
            continue                  # older commits: the kernels inside incremental.py
        if got is None:
            raise InputError(f"--baseline {commit!r}: no shearzone_graph/engines/{name}.py "
                             "at that commit in this clone")
        src = got.decode("utf-8")
        for own in ("canonical", "incremental_kernels"):
            src = src.replace(f"from .{own} import", f"from _base_{own} import")
        src = re.sub(r"from \.\.(\w+) import", r"from shearzone_graph.\1 import", src)
        src = re.sub(r"from \.(\w+) import", r"from shearzone_graph.engines.\1 import", src)
        path = folder / f"_base_{name}.py"
        path.write_text(src)
        mods[name] = path
    sys.path.insert(0, str(folder))
    try:
        out = {}
        for name, path in mods.items():
            spec = importlib.util.spec_from_file_location(f"_base_{name}", path)
            mod = importlib.util.module_from_spec(spec)
            sys.modules[f"_base_{name}"] = mod
            spec.loader.exec_module(mod)
            out[name] = mod
    finally:
        sys.path.remove(str(folder))
    rule = out["canonical"].band_from_field

    class Baseline(out["incremental"].IncrementalEngine):
        def solve(self, graph):
            Engine.check(self, graph.scene)
            band, fell_back = rule(graph, self.compute(graph), self.name)
            self.stats["tie_fallback"] = fell_back
            return band

    return Baseline()


def warm_up(engine) -> None:
    """Compile (or load) every kernel the band loop can reach, the fallback's included."""
    from shearzone_graph import RadialCutGraph, Scene, Simulation

    s = Scene(split_radius=4, fill_height=2, margin=4)
    u = np.full(s.shape, 50.0)
    u[s.target_mask()] = 0.0
    u[3, 1] = u[5, 1] = 1.0           # two mirror-image routes: the certificate fails
    engine.solve(RadialCutGraph(s, u))
    Simulation(Scene(split_radius=8, fill_height=6, disorder=0.0), engine=engine,
               rng=0).run(5, progress=False)


def time_phases(sim, bands: int) -> dict:
    """Medians over ``bands`` steps of the step's parts (seconds), and the nodes settled.

    ``repair``: the engine's ``compute`` (the notified arcs, the subtrees, the boundary
    values, the propagation); ``band rule``: the rest of ``solve`` (the path read, the
    certificate); ``observe`` and ``refresh`` as :mod:`shearzone_graph.step` times them
    (``refresh``: the refresh rule's sites, new strengths, ``graph.update``, ``notify``).
    """
    eng, st = sim.engine, sim.state
    inner, spent = eng.compute, []

    def compute(graph):
        t = time.perf_counter()
        field = inner(graph)
        spent.append(time.perf_counter() - t)
        return field

    eng.compute = compute
    rows = []
    try:
        for _ in range(bands):
            before = dict(st.timings)
            t = time.perf_counter()
            sim.step()
            total = time.perf_counter() - t
            d = {q: st.timings[q] - before[q] for q in ("solve", "observe", "refresh")}
            rows.append({"step": total, "repair": spent[-1], "band_rule": d["solve"] - spent[-1],
                         "observe": d["observe"], "refresh": d["refresh"],
                         "other": total - d["solve"] - d["observe"] - d["refresh"],
                         "settled": eng.stats.get("settled", 0)})
    finally:
        del eng.compute
    return {q: float(np.median([r[q] for r in rows])) for q in rows[0]} | {"bands": bands}


def _same(a, b) -> bool:
    return a.cost == b.cost and a.sites.tolist() == b.sites.tolist()


def measure(scene, seed: int, burn: int, pairs: int, check_every: int, baseline=None,
            lower_bound: int = 0) -> dict:
    """Transient and steady state of the current engine (and the baseline's, alternately)."""
    from scipy.sparse import csgraph

    from shearzone_graph import Simulation
    from shearzone_graph.band_rule import reference_band

    from shearzone_graph.engines import get_engine

    current = get_engine("incremental")
    warm_up(current)
    sims = {"new": Simulation(scene, engine=current, rng=seed)}
    if baseline is not None:
        warm_up(baseline)
        sims["old"] = Simulation(scene, engine=baseline, rng=seed)
    names = list(sims)
    first, trans, fallbacks = {}, {k: [] for k in names}, {k: 0 for k in names}
    settled = []
    mismatches = checks = 0
    for i in range(burn + 1):
        bands = {}
        for k in (names if i % 2 == 0 else names[::-1]):
            t = time.perf_counter()
            bands[k] = sims[k].step()
            dt = time.perf_counter() - t
            (trans[k].append(dt) if i else first.__setitem__(k, dt))
            fallbacks[k] += bool(sims[k].engine.stats.get("tie_fallback"))
        settled.append(sims["new"].engine.stats.get("settled", 0))
        if "old" in bands:
            mismatches += not _same(bands["new"], bands["old"])
    g = sims["new"].graph
    bare = lambda: csgraph.dijkstra(g.csr, directed=True, indices=g.source,  # noqa: E731
                                    return_predecessors=True)
    t = time.perf_counter()
    bare()
    tb0 = time.perf_counter() - t
    k = int(max(1, min(200, round(tb0 / max(np.median(trans["new"][-20:]), 1e-9)))))
    blocks = {n: [] for n in names}
    bares, steps = [], 0
    steady_settled, steady_fb = [], {n: 0 for n in names}
    for p in range(pairs):
        t = time.perf_counter()
        bare()
        bares.append(time.perf_counter() - t)
        order = names if p % 2 == 0 else names[::-1]
        got = {n: [] for n in names}
        for n in order:
            t = time.perf_counter()
            for _ in range(k):
                got[n].append(sims[n].step())
                steady_fb[n] += bool(sims[n].engine.stats.get("tie_fallback"))
            blocks[n].append((time.perf_counter() - t) / k)
        steady_settled.append(sims["new"].engine.stats.get("settled", 0))
        if "old" in got:
            mismatches += sum(not _same(a, b) for a, b in zip(got["new"], got["old"]))
        steps += k
        if p % max(1, check_every // k) == 0:     # the oracle on the current field
            band = sims["new"].engine.solve(g)
            checks += 1
            mismatches += not _same(band, reference_band(g))
    # the work against its lower bound: nodes the repair settled, nodes whose exact
    # cost-to-go changed (complete fields before and after, by scipy)
    work = []
    eng = sims["new"].engine
    for _ in range(lower_bound):
        before = eng.reference_cost_to_go()
        sims["new"].step()
        if "old" in sims:
            sims["old"].step()
        after_ = eng.reference_cost_to_go()   # the next band's field, which the next solve repairs
        band = sims["new"].engine.solve(g)
        total = after_[g.source]
        changed = np.abs(after_ - before) > 1e-12 * np.abs(before)
        near = changed & (np.minimum(before, after_) <= total * (1 + 4e-10))
        work.append({"settled": int(eng.stats["settled"]),
                     "invalidated": int(eng.stats["invalidated"]),
                     "changed": int(changed.sum()), "changed_below_band_cost": int(near.sum())})
        mismatches += not _same(band, reference_band(g))
        checks += 1
    phases = time_phases(sims["new"], PHASE_BANDS)
    med = float(np.median(bares))
    out = {"R_s": scene.split_radius, "H": scene.fill_height, "n_sites": scene.n_sites,
           "n_nodes": int(g.n_nodes), "bare_s": med, "steps_per_block": k, "pairs": pairs,
           "steady_bands": steps, "burn": burn, "oracle_checks": checks,
           "mismatches": int(mismatches), "settled_transient_mean": float(np.mean(settled[1:])),
           "settled_steady_last": steady_settled, "work": work, "phases": phases}
    for n in names:
        step = float(np.median(blocks[n]))
        out[n] = {"first_band_s": first[n], "transient_mean_s": float(np.mean(trans[n])),
                  "steady_step_s": step, "steady_mean_s": float(np.mean(blocks[n])),
                  "ratio": med / step,
                  "transient_fallbacks": fallbacks[n], "steady_fallbacks": steady_fb[n]}
    if "old" in names:
        out["speedup_steady"] = out["old"]["steady_step_s"] / out["new"]["steady_step_s"]
        out["speedup_transient"] = (out["old"]["transient_mean_s"]
                                    / out["new"]["transient_mean_s"])
    return out


def run(args, prog: str, argv) -> int:
    from shearzone_graph.cli.kit import writable_folder

    out = writable_folder(args.out, "--out") if args.out is not None else None
    scenes = [scene_or_error("--sizes", split_radius=R, fill_height=round(args.fill_ratio * R),
                             disorder=0.0, paths="free") for R in args.sizes]
    info = machine_info()
    print(f"machine: {describe(info)}", flush=True)
    base = None
    if args.baseline:    # a folder per commit: its kernels compile once
        folder = Path(tempfile.gettempdir()) / \
            f"shearzone-baseline-{args.baseline.replace('/', '_')}"
        folder.mkdir(exist_ok=True)
        base = baseline_engine(args.baseline, folder)
    rows = []
    for sc in scenes:
        progress(prog, f"R_s = {sc.split_radius}")
        r = measure(sc, args.seed, args.burn, args.pairs, args.check_every, base,
                    args.lower_bound)
        rows.append(r)
        line = (f"R_s = {r['R_s']:>5} H = {r['H']:>5}: bare {1e3 * r['bare_s']:.1f} ms, "
                f"step {1e3 * r['new']['steady_step_s']:.2f} ms, "
                f"bare/step {r['new']['ratio']:.1f}")
        if "old" in r:
            line += (f"; baseline step {1e3 * r['old']['steady_step_s']:.2f} ms "
                     f"(bare/step {r['old']['ratio']:.1f}), speed-up "
                     f"{r['speedup_steady']:.2f} steady, {r['speedup_transient']:.2f} "
                     f"over the first {r['burn']} bands")
        line += f"; bands differing: {r['mismatches']}"
        if r["work"]:
            w = {k: np.mean([x[k] for x in r["work"]]) for k in r["work"][0]}
            line += (f"; per band: settled {w['settled']:.0f}, changed {w['changed']:.0f} "
                     f"({w['changed_below_band_cost']:.0f} below the band's cost)")
        ph = r["phases"]
        line += ("; parts (ms): " + ", ".join(f"{q} {1e3 * ph[q]:.2f}" for q in
                                              ("repair", "band_rule", "observe", "refresh", "other"))
                 + f", {1e9 * ph['repair'] / max(ph['settled'], 1):.0f} ns per settled node")
        print(line, flush=True)
    finish(info)
    doc = {"command": " ".join([prog] + list(argv or [])), "machine": info,
           "settings": vars(args), "results": rows, "target": TARGET}
    if out is not None:
        path = out / "bench_transition.json"
        path.write_text(json.dumps(doc, indent=1, default=float))
        print(f"wrote {path}")
    return 0
