"""docs/speed.md's section on the Fig. 5 scene, from docs/figures/speed/transition/*.json.

``bench_transition.json`` (``python -m benchmarks transition``: the paired ratios, the
baseline commit, the work against its lower bound), ``bench_scale.json`` (``scale`` at
alpha = 0, H = 0.733 R_s: step and peak memory by size) and ``campaign/*/bench_transition.json``
(one run per transition point of the campaign's bounded part).
"""

from __future__ import annotations

import json
from pathlib import Path

#: The campaign: R_s = 1200, this many replicas of this many bands at each of POINTS points.
REPLICAS, BANDS, POINTS = 4, 20_000, 5


def _load(path: Path):
    return json.loads(path.read_text()) if path.is_file() else None


def campaign(points) -> dict:
    """Extrapolated cost of the campaign from the bounded runs, per code version.

    A replica costs its first band, ``burn`` bands at the transient mean and the
    remaining bands at the steady mean (blocks' mean, fallbacks included).
    """
    out = {}
    for ver in ("old", "new"):
        total, n = 0.0, 0
        for p in points:
            r = p["results"][0]
            if ver not in r:
                continue
            v = r[ver]
            rep = (v["first_band_s"] + r["burn"] * v["transient_mean_s"]
                   + (BANDS - 1 - r["burn"]) * v["steady_mean_s"])
            total += REPLICAS * rep
            n += 1
        if n:              # the mean point's cost, times the campaign's points
            total *= POINTS / n
            out[ver] = {"points": n, "cpu_s": total, "wall_2_cores_s": total / 2}
    return out


def section(data: Path, machine) -> list:
    """The section's lines (empty without data)."""
    d = data / "transition"
    tr = _load(d / "bench_transition.json")
    if tr is None:
        return []
    sc = _load(d / "bench_scale.json")
    points = [x for x in (_load(p) for p in sorted((d / "campaign").glob("*/bench_transition.json")))
              if x]
    out = ["## The transition: alpha = 0, H = 0.733 R_s (the Fig. 5 scene)", "",
           f"Free paths, stencil 8, midpoint rule. Machine: {machine(tr)}. Each size in one "
           "process: the first band (a full solve), the first "
           f"{tr['results'][0]['burn']} bands (transient mean), then blocks of band steps paired "
           "with a bare `csgraph.dijkstra` with predecessors (medians). `baseline` is the "
           f"incremental engine and band rule of commit {tr['settings'].get('baseline')}, run "
           "alternately in the same process with the same seed; every band of the two runs and "
           "periodic oracle checks compared (sites and cost).", "",
           "| R_s | H | bare (ms) | step (ms) | bare / step | baseline step (ms) | baseline "
           "bare / step | speed-up (steady) | speed-up (first bands) | first-band mean (ms) | "
           "bands differing |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in tr["results"]:
        o = r.get("old", {})
        out.append(f"| {r['R_s']} | {r['H']} | {1e3 * r['bare_s']:.1f} | "
                   f"{1e3 * r['new']['steady_step_s']:.2f} | {r['new']['ratio']:.1f} | "
                   + (f"{1e3 * o['steady_step_s']:.2f} | {o['ratio']:.1f} | "
                      f"{r['speedup_steady']:.2f} | {r['speedup_transient']:.2f} | "
                      if o else "- | - | - | - | ")
                   + f"{1e3 * r['new']['transient_mean_s']:.1f} | {r['mismatches']} |")
    met = all(r["new"]["ratio"] >= tr["target"] for r in tr["results"])
    out += ["", f"Target: bare / step >= {tr['target']:g} in the steady state at R_s = 600 and "
            f"1200: **{'met' if met else 'not met'}**.", ""]
    rows = [r for r in tr["results"] if r.get("phases")]
    if rows:
        out += [f"Where the current step's time goes (medians over {rows[0]['phases']['bands']} "
                "steady bands after the paired blocks, each part timed alone): `repair` is the "
                "engine's compute (the notified arcs classified, the invalidated subtrees, their "
                "boundary values, the propagation), `band rule` the rest of the solve (the path, "
                "the certificate), `refresh` the refresh rule's sites, the new strengths, "
                "`graph.update` and the notification.", "",
                "| R_s | step (ms) | repair (ms) | band rule (ms) | observe (ms) | refresh (ms) | "
                "other (ms) | settled | repair per settled node (ns) |",
                "|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            p = r["phases"]
            out.append(f"| {r['R_s']} | {1e3 * p['step']:.2f} | {1e3 * p['repair']:.2f} | "
                       f"{1e3 * p['band_rule']:.2f} | {1e3 * p['observe']:.2f} | "
                       f"{1e3 * p['refresh']:.2f} | {1e3 * p['other']:.2f} | "
                       f"{p['settled']:.0f} | {1e9 * p['repair'] / max(p['settled'], 1):.0f} |")
        out.append("")
        out += ["What the target asks of the repair, per size: the bare solve's time per node "
                "(all nodes), the fraction of the nodes whose cost-to-go changes per band (the "
                "lower bound below), and the repair time per settled node that would make the "
                "step bare / target, the other parts staying as timed (the parts are timed after the pairs, not paired with the bare solve, so the load may differ).", "",
                "| R_s | bare per node (ns) | changed per band | repair per settled node "
                "needed (ns) | measured (ns) |", "|---|---|---|---|---|"]
        for r in rows:
            p = r["phases"]
            need = (r["bare_s"] / tr["target"] - (p["step"] - p["repair"])) / max(p["settled"], 1)
            work = r.get("work") or []
            ch = (f"{sum(x['changed'] for x in work) / len(work) / r['n_nodes']:.1%}"
                  if work else "-")
            out.append(f"| {r['R_s']} | {1e9 * r['bare_s'] / r['n_nodes']:.0f} | {ch} | "
                       f"{1e9 * need:.0f} | {1e9 * p['repair'] / max(p['settled'], 1):.0f} |")
        out.append("")
    rows = [r for r in tr["results"] if r.get("work")]
    if rows:
        out += ["Work per band against its lower bound (mean over the bands measured): nodes the "
                "repair settled, nodes whose exact cost-to-go changed (complete fields before and "
                "after the refresh, by scipy), and of those the ones at or below the band's cost "
                "(what any exact repair with the same early stop must recompute).", "",
                "| R_s | bands | invalidated | settled | changed | changed, below the band's cost |",
                "|---|---|---|---|---|---|"]
        for r in rows:
            w = {k: sum(x[k] for x in r["work"]) / len(r["work"]) for k in r["work"][0]}
            out.append(f"| {r['R_s']} | {len(r['work'])} | {w['invalidated']:.0f} | "
                       f"{w['settled']:.0f} | {w['changed']:.0f} | "
                       f"{w['changed_below_band_cost']:.0f} |")
        out.append("")
    if sc:
        from .scale import scale_table

        out += [f"Band step and peak memory by size (`{sc['command']}`; one process per size, "
                "one at a time; `bound` is `sizing.estimate(scene, engine, bands=..., "
                "runtime=True)`, the upper bound on a run's peak):", ""]
        tab = scale_table(sc["rows"])
        out += [tab[0] + " bound (MiB) |", tab[1] + "---|"]
        out += [t + f" {r['upper_bound_MiB']:.0f} |" for t, r in zip(tab[2:], sc["rows"])]
        ex = sc["exponents"]
        names = {"band_step_s": "band step", "first_band_s": "first band",
                 "peak_over_start_MiB": "peak memory over the start"}
        cells = ", ".join(f"{names.get(q, q)} k = {v:.2f}" for q, d in ex.items()
                          for v in d.values())
        out += ["", f"Growth in sites, y ~ n_sites^k over these sizes: {cells}.", ""]
    if points:
        c = campaign(points)
        hs = ", ".join(str(p["results"][0]["H"]) for p in points)
        out += [f"The campaign (R_s = 1200, {REPLICAS} replicas x {BANDS} bands at "
                f"{POINTS} transition points), extrapolated from one bounded run at each of "
                f"{len(points)} of them "
                f"(H = {hs}; each the first band, {points[0]['results'][0]['burn']} transient "
                "bands and paired steady blocks, current and baseline code alternately): a "
                "replica costs its first band + the transient bands at their mean + the rest "
                "at the steady blocks' mean; wall time on 2 cores assumes two replicas at a "
                "time at full speed (the replicas section measures what a second worker gets).",
                "", "| code | CPU (h) | wall on 2 cores (min) |", "|---|---|---|"]
        for ver, name in (("old", "baseline"), ("new", "current")):
            if ver in c:
                out.append(f"| {name} | {c[ver]['cpu_s'] / 3600:.2f} | "
                           f"{c[ver]['wall_2_cores_s'] / 60:.0f} |")
        out.append("")
    return out
