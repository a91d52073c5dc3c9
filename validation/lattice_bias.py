"""How the alpha = 1 lattice approaches the continuum Unger model.

Run as ``python validation/lattice_bias.py --out DIR``. For stencils 8 and 16
and R_s = 30, 90, 300, 1000 (free paths, midpoint rule, disorder = 1.0) it
measures on the lattice

* ``R_c/R_s`` (end of the open band) at H/R_s = 0.25, 0.5, 0.7,
* ``h_top/R_s`` (end of the closed band) at H/R_s = 1.0, 2.0,
* the switch point: the H/R_s where the lattice band turns from open to
  closed, found by bisection on the integer H (reported as the midpoint
  between the last open and the first closed H, over R_s),

and compares each with the continuum value at the same H/R_s (the integer H
used on the lattice, divided by R_s). It also records the continuum numbers
quoted in ``docs/continuum.md`` (surface radii, dome heights, transition,
agreement of the two continuum methods, the small-H asymptote), so every
number in that document comes from this script.

Writes ``DIR/lattice_bias.csv``, ``DIR/lattice_bias.json`` and
``DIR/lattice_bias.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from shearzone_graph.continuum import (discretised_band, discretised_transition,  # noqa: E402
                                       small_height_gap, unger_curves, unger_transition)
from shearzone_graph.engines import minimal_band  # noqa: E402
from shearzone_graph.scene import Scene  # noqa: E402
from shearzone_graph.strength import strength_field  # noqa: E402

RADII = (30, 90, 300, 1000)
STENCILS = (8, 16)
RC_RATIOS = (0.25, 0.5, 0.7)
HTOP_RATIOS = (1.0, 2.0)


def lattice_band(R_s: int, H: int, stencil: int):
    """The alpha = 1 lattice band: kind, end, cost, wall contact, seconds."""
    # The continuum band never leans outward, so a margin of R_s/10 (the
    # Scene default without the H/4 term) is ample; wall contact is recorded.
    scene = Scene(split_radius=R_s, fill_height=H, disorder=1.0, stencil=stencil,
                  paths="free", margin=max(3, math.ceil(R_s / 10)))
    t = time.perf_counter()
    band = minimal_band(scene, strength_field(scene, rng=0), engine="scipy")
    return band.kind, band.end, band.cost, band.touched_wall, time.perf_counter() - t


def lattice_switch(R_s: int, stencil: int, log):
    """Bisection on integer H for the open -> closed switch of the lattice band."""
    kinds = {}

    def kind(H):
        if H not in kinds:
            kinds[H] = lattice_band(R_s, H, stencil)[0]
        return kinds[H]

    lo, hi = max(1, round(0.55 * R_s)), round(0.95 * R_s)
    while kind(lo) != "open":
        lo = max(1, lo // 2)
    while kind(hi) != "closed":
        hi = 2 * hi
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if kind(mid) == "open":
            lo = mid
        else:
            hi = mid
    log(f"  switch R_s={R_s} stencil={stencil}: open at H={lo}, closed at H={hi} "
        f"({len(kinds)} solves)")
    return lo, hi


def run(out: str, radii=RADII, stencils=STENCILS, log=print) -> dict:
    os.makedirs(out, exist_ok=True)
    t0 = time.perf_counter()
    tr = unger_transition()
    rows = []
    for stencil in stencils:
        for R_s in radii:
            for quantity, ratios in (("Rc_over_Rs", RC_RATIOS), ("htop_over_Rs", HTOP_RATIOS)):
                for ratio in ratios:
                    H = max(1, round(ratio * R_s))
                    kind, end, cost, wall, sec = lattice_band(R_s, H, stencil)
                    c = unger_curves([H / R_s]).iloc[0]
                    want = "open" if quantity == "Rc_over_Rs" else "closed"
                    lat = (end[0] if kind == "open" else end[1]) / R_s
                    cont = float(c[quantity])
                    S_cont = float(c["S_open" if kind == "open" else "S_closed"])
                    rows.append(dict(
                        stencil=stencil, R_s=R_s, quantity=quantity, H_over_Rs_nominal=ratio,
                        H=H, H_over_Rs=H / R_s, kind=kind, expected_kind=want,
                        lattice=lat if kind == want else math.nan, continuum=cont,
                        difference=(lat - cont) if kind == want else math.nan,
                        lattice_end_r=end[0], lattice_end_h=end[1],
                        cost_ratio=cost / (R_s ** 4 * S_cont) if math.isfinite(S_cont) else math.nan,
                        touched_wall=wall, seconds=round(sec, 3)))
                    log(f"  stencil={stencil} R_s={R_s} H={H}: {kind} end={end} "
                        f"{quantity}: lattice {rows[-1]['lattice']:.5f} continuum {cont:.5f} "
                        f"({sec:.1f}s)")
            lo, hi = lattice_switch(R_s, stencil, log)
            sw = (lo + hi) / 2 / R_s
            rows.append(dict(stencil=stencil, R_s=R_s, quantity="switch", H_over_Rs_nominal=math.nan,
                             H=hi, H_over_Rs=hi / R_s, kind="closed", expected_kind="closed",
                             lattice=sw, continuum=tr.switch, difference=sw - tr.switch,
                             lattice_end_r=-1, lattice_end_h=-1, cost_ratio=math.nan,
                             touched_wall=False, seconds=math.nan))

    import pandas as pd

    df = pd.DataFrame(rows)
    df.to_csv(os.path.join(out, "lattice_bias.csv"), index=False)

    # Continuum numbers quoted in the docs, and the check of the two methods.
    check_ratios = (0.25, 0.5, 0.7, 1.0, 2.0, 3.0)
    cont = unger_curves(check_ratios)
    methods = []
    for H in check_ratios:
        row = cont[cont.H_over_Rs == H].iloc[0]
        for kind, col, scol in (("open", "Rc_over_Rs", "S_open"),
                                ("closed", "htop_over_Rs", "S_closed")):
            if not math.isfinite(row[col]):
                continue
            e, S = discretised_band(H, kind)
            methods.append(dict(H_over_Rs=H, kind=kind, shooting_end=float(row[col]),
                                discretised_end=e, rel_diff_end=abs(e / row[col] - 1),
                                shooting_S=float(row[scol]), discretised_S=S,
                                rel_diff_S=abs(S / row[scol] - 1)))
    sw_disc = discretised_transition()
    asym = []
    for H in (0.02, 0.05, 0.1, 0.2, 0.3):
        gap = 1 - float(unger_curves([H]).Rc_over_Rs[0])
        asym.append(dict(H_over_Rs=H, gap=gap, leading=H ** 2 / 2,
                         coef4=(gap - H ** 2 / 2) / H ** 4,
                         coef6=(gap - float(small_height_gap(H))) / H ** 6))
    summary = dict(
        continuum=dict(
            Rc_over_Rs={str(h): float(cont[cont.H_over_Rs == h].Rc_over_Rs.iloc[0])
                        for h in RC_RATIOS},
            htop_over_Rs={str(h): float(cont[cont.H_over_Rs == h].htop_over_Rs.iloc[0])
                          for h in HTOP_RATIOS + (3.0,)},
            switch=tr.switch, closed_appears=tr.closed_appears, open_vanishes=tr.open_vanishes,
            Rc_at_switch=tr.Rc_at_switch, htop_at_switch=tr.htop_at_switch,
            Rc_at_vanish=tr.Rc_at_vanish, htop_at_appear=tr.htop_at_appear,
            S_at_switch=float(unger_curves([tr.switch]).S_open[0]),
            switch_discretised=sw_disc, switch_rel_diff=abs(sw_disc / tr.switch - 1),
            methods=methods, asymptote=asym),
        lattice=[{k: (None if isinstance(v, float) and math.isnan(v) else
                      (v.item() if hasattr(v, "item") else v)) for k, v in r.items()}
                 for r in rows],
        seconds=time.perf_counter() - t0,
    )
    with open(os.path.join(out, "lattice_bias.json"), "w") as f:
        json.dump(summary, f, indent=1)
    plot(df, tr, os.path.join(out, "lattice_bias.png"))
    log(f"done in {summary['seconds']:.0f} s")
    return summary


def plot(df, tr, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    # (a) continuum curves with the lattice points of R_s = 300 and 1000
    ax = axes[0]
    grid = np.linspace(0.02, 2.2, 220)
    cur = unger_curves(grid)
    ax.plot(cur.H_over_Rs, cur.Rc_over_Rs, "k-", label="continuum $R_c/R_s$")
    ax.plot(cur.H_over_Rs, cur.htop_over_Rs, "k--", label="continuum $h_{top}/R_s$")
    ax.axvspan(tr.closed_appears, tr.open_vanishes, color="0.85", label="hysteresis")
    ax.axvline(tr.switch, color="0.5", lw=0.8)
    marks = {8: "o", 16: "s"}
    for (st, R), g in df[df.quantity != "switch"].groupby(["stencil", "R_s"]):
        if R not in (300, 1000):
            continue
        ax.plot(g.H_over_Rs, g.lattice, marks[st], mfc="none" if R == 300 else None,
                label=f"lattice, stencil {st}, $R_s$={R}", ms=6)
    ax.set_xlabel("$H/R_s$")
    ax.set_ylabel("$R_c/R_s$, $h_{top}/R_s$")
    ax.set_title("(a) alpha = 1: continuum and lattice")
    ax.legend(fontsize=7)
    # (b) deviation lattice - continuum vs R_s
    ax = axes[1]
    styles = {8: "-", 16: "--"}
    for (st, q, hn), g in df[df.quantity != "switch"].groupby(
            ["stencil", "quantity", "H_over_Rs_nominal"]):
        lab = ("$R_c$" if q == "Rc_over_Rs" else "$h_{top}$") + f" at {hn:g}, st {st}"
        ax.plot(g.R_s, g.difference, styles[st], marker=marks[st], label=lab)
    ax.axhline(0, color="k", lw=0.6)
    ax.set_xscale("log")
    ax.set_xlabel("$R_s$")
    ax.set_ylabel("lattice - continuum (units of $R_s$)")
    ax.set_title("(b) lattice bias")
    ax.legend(fontsize=6, ncol=2)
    # (c) switch point
    ax = axes[2]
    for st, g in df[df.quantity == "switch"].groupby("stencil"):
        ax.plot(g.R_s, g.lattice, styles[st], marker=marks[st], label=f"lattice, stencil {st}")
    ax.axhline(tr.switch, color="k", label=f"continuum switch {tr.switch:.4f}")
    ax.axhspan(tr.closed_appears, tr.open_vanishes, color="0.85", label="continuum hysteresis")
    ax.set_xscale("log")
    ax.set_xlabel("$R_s$")
    ax.set_ylabel("switch $H/R_s$")
    ax.set_title("(c) open -> closed switch")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--radii", type=int, nargs="+", default=list(RADII))
    p.add_argument("--stencils", type=int, nargs="+", default=list(STENCILS))
    a = p.parse_args(argv)
    run(a.out, tuple(a.radii), tuple(a.stencils), log=lambda m: print(m, flush=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
