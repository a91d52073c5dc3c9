"""The speed/accuracy trade, measured.

At a reference scene (H/R_s = 0.5, alpha = 0.5, free paths, midpoint rule,
refresh nn) measure R_c/R_s and W/R_s^(2/3) and the compute time while the
lattice size R_s, the number of bands, the stencil and the engine vary. The
error of each run is split into

* statistical: the run's own jackknife error bar;
* systematic: the distance from the reference run (largest R_s, most bands,
  same stencil), minus nothing: it includes the finite-size effect.

    python benchmarks/accuracy.py --out docs/figures/accuracy [--quick]

Writes accuracy.csv, accuracy.json and accuracy.png, and prints the
recommendation table used in docs/accuracy.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

import shearzone_graph as szg
from shearzone_graph import Scene, simulate

RATIO, ALPHA = 0.5, 0.5


def run(rs, bands, stencil, engine, seed):
    s = Scene(split_radius=rs, fill_height=int(round(RATIO * rs)), disorder=ALPHA, stencil=stencil)
    t0 = time.perf_counter()
    r = simulate(s, bands=bands, engine=engine, rng=seed, observe=("omega",), progress=False)
    wall = time.perf_counter() - t0
    return dict(split_radius=rs, bands=bands, stencil=stencil, engine=r.engine, seconds=wall,
                Rc=r.surface.position / rs, Rc_err=r.surface.position_err / rs,
                W=r.surface.width / rs ** (2 / 3), W_err=r.surface.width_err / rs ** (2 / 3),
                status=r.surface.status, burn_in=r.burn_in)


def recommend(df):
    """Cheapest (stencil, R_s, bands) meeting each relative accuracy in R_c/R_s, robustly.

    A configuration qualifies only if every run of it and every longer run at the
    same R_s and stencil meet the target (a single run can be lucky).
    """
    rec = []
    trials = df[df["role"] == "trial"]
    for target in (0.05, 0.02, 0.01, 0.005):
        best = None
        for (st, rs), sub in trials.groupby(["stencil", "split_radius"]):
            for b in sorted(sub["bands"].unique()):
                longer = sub[sub["bands"] >= b]
                if (longer["Rc_total_rel"] <= target).all():
                    here = sub[sub["bands"] == b]
                    fast = here.sort_values("seconds").iloc[0]
                    if best is None or fast["seconds"] < best["seconds"]:
                        best = dict(target=target, split_radius=int(rs), bands=int(b),
                                    stencil=int(st), engine=fast["engine"],
                                    seconds=float(fast["seconds"]),
                                    achieved=float(here["Rc_total_rel"].max()))
                    break
        rec.append(best or dict(target=target, split_radius=None, bands=None, stencil=None,
                                engine=None, seconds=None, achieved=None))
    return rec


def main(argv=None):
    p = argparse.ArgumentParser()
    p.add_argument("--out", default="out/accuracy")
    p.add_argument("--quick", action="store_true", help="a small smoke form")
    p.add_argument("--from-csv", default=None, help="redo the analysis of an earlier run's CSV")
    a = p.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    if a.quick:
        sizes, band_list, ref = (10, 20), (100, 200), (20, 400)
        engines = ("scipy",)
    else:
        sizes, band_list, ref = (15, 30, 60, 120), (500, 1000, 2000, 4000), (120, 8000)
        engines = ("scipy", "incremental")
    rows = []
    for stencil in (() if a.from_csv else (8, 16)):
        rows.append(dict(run(ref[0], ref[1], stencil, "auto", 1), role="reference"))
        for rs in sizes:
            for bands in band_list:
                for eng in engines:
                    if eng == "incremental" and szg.IncrementalEngine().unsupported(
                            Scene(split_radius=rs, fill_height=2)) is not None:
                        continue
                    rows.append(dict(run(rs, bands, stencil, eng, 2), role="trial"))
                    print({k: (round(v, 4) if isinstance(v, float) else v)
                           for k, v in rows[-1].items()}, flush=True)
    df = pd.read_csv(a.from_csv) if a.from_csv else pd.DataFrame(rows)
    refs = df[df["role"] == "reference"].set_index("stencil")
    df = df[[c for c in df.columns if not c.endswith(("_sys", "_total", "_total_rel"))]].copy()
    for q in ("Rc", "W"):
        df[f"{q}_sys"] = (df[q] - df["stencil"].map(refs[q])).abs()
        df[f"{q}_total"] = np.sqrt(df[f"{q}_sys"] ** 2 + df[f"{q}_err"] ** 2)
    df["Rc_total_rel"] = df["Rc_total"] / df["stencil"].map(refs["Rc"])
    df.to_csv(out / "accuracy.csv", index=False)
    rec = recommend(df)
    trials = df[df["role"] == "trial"]
    (out / "accuracy.json").write_text(json.dumps(
        {"version": szg.__version__, "ratio": RATIO, "alpha": ALPHA,
         "reference": refs.reset_index().to_dict("records"), "recommendation": rec}, indent=2,
        default=float))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, q, lab in ((axes[0], "Rc", "R_c/R_s"), (axes[1], "W", "W/R_s^(2/3)")):
        for (st, rs), sub in trials.groupby(["stencil", "split_radius"]):
            sub = sub.sort_values("seconds")
            ax.loglog(sub["seconds"], sub[f"{q}_total"], "o-" if st == 8 else "s--", ms=4,
                      label=f"stencil {st}, R_s={rs}")
        ax.set_xlabel("compute time (s)")
        ax.set_ylabel(f"total error of {lab} (stat + sys vs reference)")
    axes[0].legend(fontsize=7)
    fig.savefig(out / "accuracy.png", dpi=120, bbox_inches="tight")
    print(pd.DataFrame(rec).to_string(index=False))


if __name__ == "__main__":
    main()
