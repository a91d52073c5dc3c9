"""The band rule's effect on the ensemble: R_c and W on every engine and under each tie convention.

    python -m benchmarks.ties [--quick] [--out docs/figures/ties/ties.csv]

For each of the 8 variants (paths x cost rule x stencil) at R_s = 30, H = 15,
alpha = 0.5 (and larger R_s for the variants with ties), one seed per scene:

* every engine that serves the scene, tie convention ``share``: R_c, W, m must
  be identical (the bands are);
* the fastest engine under each convention (``share``: a band with k tied final
  steps counts 1/k for each; ``canonical``: only the end the rule picks, the
  smallest r; ``outer``: only the last tied end): the shift a one-sided
  convention causes, in sites and in error bars.

Writes one CSV row per (scene, engine, convention) and prints a Markdown table.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

from shearzone_graph import Scene, Simulation
from shearzone_graph.engines import engines_for, fastest_engine

VARIANTS = [(p, c, s) for p in ("free", "directed") for c in ("midpoint", "arrival")
            for s in (8, 16)]
FIELDS = ["R_s", "H", "alpha", "paths", "cost_rule", "stencil", "engine", "ties", "bands", "seed",
          "R_c", "R_c_err", "W", "W_err", "m", "tied_fraction", "seconds"]


def run_one(scene, engine, ties, bands, seed):
    t0 = time.perf_counter()
    sim = Simulation(scene, engine=engine, rng=seed, ties=ties)
    tied = 0
    for _ in range(bands):
        tied += len(sim.step().tied_ends) > 1
    res = sim.result()
    sm = res.summary()
    return {"R_s": scene.split_radius, "H": scene.fill_height, "alpha": scene.disorder,
            "paths": scene.paths, "cost_rule": scene.cost_rule, "stencil": scene.stencil,
            "engine": engine, "ties": ties, "bands": bands, "seed": seed,
            "R_c": sm["R_c"], "R_c_err": sm["R_c_err"], "W": sm["W"], "W_err": sm["W_err"],
            "m": sm["m"], "tied_fraction": tied / bands, "seconds": time.perf_counter() - t0}


def markdown(csv_path) -> str:
    """The table of docs/model.md ("The measured effect"), from the CSV this module writes."""
    import pandas as pd

    d = pd.read_csv(csv_path)
    lines = ["| R_s | variant | engines | R_c (every engine) | W | bands with tied ends | "
             "R_c canonical / outer | one-sided shift | W canonical / outer |",
             "|---|---|---|---|---|---|---|---|---|"]
    keys = ["R_s", "paths", "cost_rule", "stencil"]
    for (R_s, paths, rule, st), g in d.groupby(keys, sort=False):
        sh = g[g.ties == "share"]
        one = {t: g[g.ties == t].iloc[0] for t in ("canonical", "outer")}
        rc, w = sh.R_c.unique(), sh.W.unique()
        same = len(rc) == 1 and len(w) == 1
        rc_txt = (f"{rc[0]:.3f} +- {sh.R_c_err.iloc[0]:.3f}" if same
                  else "differ: " + ", ".join(f"{x:.3f}" for x in rc))
        shift = (one["outer"].R_c - one["canonical"].R_c) / 2
        lines.append(
            f"| {R_s} | {paths}/{rule}/{st} | {len(sh)} | {rc_txt} | {w[0]:.3f} | "
            f"{sh.tied_fraction.iloc[0]:.3f} | {one['canonical'].R_c:.3f} / {one['outer'].R_c:.3f} | "
            f"{shift:+.3f} ({abs(shift) / sh.R_c_err.iloc[0]:.1f} err) | "
            f"{one['canonical'].W:.3f} / {one['outer'].W:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.ties", description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="R_s = 30 only, 500 bands")
    p.add_argument("--out", default="docs/figures/ties/ties.csv")
    p.add_argument("--bands", type=int, default=2000)
    p.add_argument("--seed", type=int, default=2007)
    p.add_argument("--markdown", action="store_true",
                   help="print the Markdown table of an existing --out CSV and stop")
    a = p.parse_args(argv)
    if a.markdown:
        print(markdown(a.out), end="")
        return 0
    bands = 500 if a.quick else a.bands
    sizes = [(30, 15)] if a.quick else [(30, 15), (90, 45), (300, 150)]
    rows = []
    for R_s, H in sizes:
        for paths, rule, stencil in VARIANTS:
            s = Scene(split_radius=R_s, fill_height=H, disorder=0.5, paths=paths, cost_rule=rule,
                      stencil=stencil)
            if R_s == 30:
                engines = engines_for(s)
            else:
                engines = [fastest_engine(s)]
                if R_s == 300 and (paths, rule, stencil) not in (
                        ("free", "midpoint", 8), ("free", "arrival", 8), ("free", "midpoint", 16)):
                    continue
            for e in engines:
                conventions = ("share", "canonical", "outer") if e == engines[-1] else ("share",)
                for ties in conventions:
                    row = run_one(s, e, ties, bands, a.seed)
                    rows.append(row)
                    print(f"R_s={R_s:4d} {paths:8s} {rule:8s} {stencil:2d} {e:12s} {ties:9s} "
                          f"R_c={row['R_c']:8.3f} +- {row['R_c_err']:.3f}  W={row['W']:6.3f}  "
                          f"tied={row['tied_fraction']:.3f}  {row['seconds']:.1f}s",
                          file=sys.stderr, flush=True)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS)
        w.writeheader()
        w.writerows(rows)
    print(f"wrote {out} ({len(rows)} rows)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
