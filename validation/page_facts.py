"""Numbers the validation page states that are derived from several committed values.

``facts(records, src)`` computes them from the regraded records and the committed
tables (``src``: the entries' CSVs; the calibration's in ``docs/figures/accuracy``), and
the preamble reads them as ``{{facts NAME FORMAT}}`` fields, like any entry's number.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .common import K_SIGMA
from .schema import read_table

ACCURACY = Path(__file__).resolve().parents[1] / "docs" / "figures" / "accuracy"
DOCS = Path(__file__).resolve().parents[1] / "docs" / "figures" / "validation"

#: m strictly inside this band is "in the transition" (neither open nor closed)
TRANSITION_M = (0.05, 0.95)
#: the largest m_err a transition point at the two largest sizes may have
M_ERR_LIMIT = 0.05
#: a replica whose m lies outside this band stayed open or closed through its kept bands
STUCK = (0.1, 0.9)


def _transition(t: pd.DataFrame, rs: int) -> pd.DataFrame:
    s = t[t["split_radius"] == rs].copy()
    s["x"] = s["fill_height"] / s["split_radius"]
    lo, hi = TRANSITION_M
    return s[(s["m"] > lo) & (s["m"] < hi)].sort_values("x")


def fig5_facts(src: Path, rec: dict) -> dict:
    """Fig. 5 at its two largest sizes: independent samples, tau's growth, the width."""
    t = read_table(Path(src) / "fig5.csv")
    sizes = sorted(t["split_radius"].unique())
    small, big = int(sizes[-2]), int(sizes[-1])
    tb, ts = _transition(t, big), _transition(t, small)
    # n_eff = N / tau_int (N: the bands kept after the burn-in), as stats.n_eff counts them
    neff = (tb["bands"] - tb["burn_in"]) / tb["tau_open"]
    # tau_open at the largest size over tau_open at the next one: at each height both sizes
    # share, and between each large-size point and the nearest height of the smaller size
    pairs = []
    for r in tb.itertuples():
        near = ts.iloc[(ts["x"] - r.x).abs().argsort()[:1]].iloc[0]
        pairs.append({"x_big": r.x, "x_small": float(near["x"]),
                      "ratio": r.tau_open / float(near["tau_open"])})
    shared = [p for p in pairs if abs(p["x_big"] - p["x_small"]) < 1e-9]
    other = [p for p in pairs if abs(p["x_big"] - p["x_small"]) >= 1e-9]
    fits = {int(f["split_radius"]): f for f in rec["parameters"]["fits"]}
    wb, ws = fits[big], fits[small]
    d = wb["width"] - ws["width"]
    # the campaign's runs (fig5_runs.csv): those it ran carry an engine; the rest are the
    # single runs of the earlier grid, kept as replica 0
    runs = read_table(Path(src) / "fig5_runs.csv")
    ran = runs[runs["engine"].notna()]
    run_h = ran[ran["split_radius"] == big]["wall_s"] / 3600
    short = []
    for r in t[(t["split_radius"] >= rec["parameters"]["replicas_from"][0])].itertuples():
        if r.replicas < rec["parameters"]["replicas_from"][1]:
            short.append(f"R_s = {int(r.split_radius)}, H/R_s = {r.x:.3g}: {int(r.replicas)}")
    inside = t[(t["split_radius"].isin([small, big])) & (t["m"] > TRANSITION_M[0])
               & (t["m"] < TRANSITION_M[1])]
    # at the largest size: how many replicas of the transition points stayed in one state
    # (m below 0.1 or above 0.9), and the replicas each point would need for the m_err limit
    ib = inside[inside["split_radius"] == big]
    keys = set(zip(ib["split_radius"], ib["fill_height"]))
    rb = runs[[k in keys for k in zip(runs["split_radius"], runs["fill_height"])]]
    stuck = int(((rb["m"] < STUCK[0]) | (rb["m"] > STUCK[1])).sum())
    need = [int(np.ceil(r.replicas * (r.m_err / M_ERR_LIMIT) ** 2)) for r in ib.itertuples()
            if r.replicas > 1]
    h_run = float(run_h.median()) if len(run_h) else float("nan")
    have = [int(r.replicas) for r in ib.itertuples() if r.replicas > 1]
    more = sum(max(n - h, 0) for n, h in zip(need, have))
    # the replicas' spread against their own errors, per point (the calibration ratio there)
    ratio = [float(g["m"].std(ddof=1) / np.sqrt(np.mean(g["m_err"] ** 2)))
             for _, g in rb.groupby("fill_height") if len(g) > 1 and (g["m_err"] > 0).all()]
    return {
        "big": big, "small": small,
        "run_h_min": float(run_h.min()) if len(run_h) else float("nan"),
        "run_h_max": float(run_h.max()) if len(run_h) else float("nan"),
        "campaign_runs": int(len(ran)), "campaign_h": float(ran["wall_s"].sum() / 3600),
        "kept_runs": int(len(runs) - len(ran)),
        "points_short": len(short),
        "short_text": "; ".join(short) if short else "none",
        "m_err_max_inside": float(inside["m_err"].max()) if len(inside) else float("nan"),
        "m_err_limit_met": "yes" if len(inside) and (inside["m_err"] <= M_ERR_LIMIT).all()
        else "no",
        "big_runs_inside": int(len(rb)), "big_stuck": stuck,
        # the runs that record the too-short flag (the kept earlier single runs predate it)
        "big_flag_known": int(rb["error_too_short"].notna().sum()),
        "big_flagged": int((rb["error_too_short"] == 1).sum()),
        "stuck_lo": STUCK[0], "stuck_hi": STUCK[1],
        "big_m_spread_max": float(ib["m_spread"].max()) if len(ib) else float("nan"),
        "big_spread_ratio_min": min(ratio, default=float("nan")),
        "big_spread_ratio_max": max(ratio, default=float("nan")),
        "big_needed_max": max(need, default=0), "big_needed_total": sum(need),
        "big_needed_more": more, "big_needed_h": more * h_run if need else float("nan"),
        "big_needed_text": (
            f"Reaching the limit needs about {more} more replicas over these points "
            f"({sum(need)} in all, up to {max(need)} at one; about {more * h_run:.1f} h of one "
            "core at this run length)" if more else
            "The replicas the table holds meet the limit at every point of this size"),
        "m_err_limit": M_ERR_LIMIT, "m_lo": TRANSITION_M[0], "m_hi": TRANSITION_M[1],
        "sizes_text": ", ".join(str(int(r)) for r in sizes[:-1]) + f" and {int(sizes[-1])}",
        "dense_step": float(min(np.diff(sorted(t[t["split_radius"] == big]["x"])))),
        "neff_min": float(neff.min()), "neff_max": float(neff.max()),
        "neff_x_lo": float(tb["x"].min()), "neff_x_hi": float(tb["x"].max()),
        "tau_shared_x": shared[0]["x_big"] if shared else None,
        "tau_shared_ratio": shared[0]["ratio"] if shared else None,
        "tau_other_ratio_min": min(p["ratio"] for p in other) if other else None,
        "tau_other_ratio_max": max(p["ratio"] for p in other) if other else None,
        "width_small": ws["width"], "width_big": wb["width"], "width_big_err": wb["width_err"],
        # the width between the two largest sizes, in errors of the difference
        "width_change": ("does not change beyond its errors" if abs(d) <= K_SIGMA * (
            wb["width_err"] ** 2 + ws["width_err"] ** 2) ** 0.5 else
            ("shrinks" if d < 0 else "grows")),
        "width_change_sig": abs(d) / (wb["width_err"] ** 2 + ws["width_err"] ** 2) ** 0.5,
        "tau_small_min": float(ts["tau_open"].min()), "tau_small_max": float(ts["tau_open"].max()),
        "tau_big_min": float(tb["tau_open"].min()), "tau_big_max": float(tb["tau_open"].max()),
        "burn_in_big_max": int(tb["burn_in"].max()),
        "bands_big": int((tb["bands_per_run"] if "bands_per_run" in tb else tb["bands"]).max()),
    }


def fig3_facts(src: Path, rec: dict | None = None) -> dict:
    """Fig. 3 at its largest size: the replicas' pooled within-run error against their spread,
    and the extension's runs (``extended_with`` of the record)."""
    t = read_table(Path(src) / "fig3.csv")
    s = t[(t["split_radius"] == t["split_radius"].max()) & t["W_within_err"].notna()]
    r = s["W_within_err"] / s["W_err"]
    ext = (rec or {}).get("extended_with", [])
    out = {"within_ratio_min": float(r.min()), "within_ratio_max": float(r.max())}
    sizes = sorted(t["split_radius"].unique())
    if len(sizes) >= 2:
        out["size_factor"] = float(sizes[-1] / sizes[-2])   # what the two largest sizes span
    out["rejected_lines"] = rejected_lines((rec or {}).get("parameters", {}))
    if ext:
        reps = {int(e["replicas"]) for e in ext}
        out.update(ext_rs=int(max(e["split_radius"] for e in ext)), ext_points=len(ext),
                   ext_replicas=min(reps), ext_bands=int(max(e["bands"] for e in ext)),
                   ext_runs=sum(int(e["replicas"]) for e in ext),
                   ext_bands_total=sum(int(e["bands"]) * int(e["replicas"]) for e in ext),
                   ext_compute_s=sum(float(e["compute_s"]) for e in ext),
                   ext_h_min=int(min(e["fill_height"] for e in ext)),
                   ext_h_max=int(max(e["fill_height"] for e in ext)),
                   ext_dof=min(reps) - 1)
    return out


def rejected_lines(params: dict, x_max: float = 0.5) -> str:
    """Which of Fig. 3's line fits W ~ R_s^k at fixed H/R_s <= ``x_max`` (those the collapse's
    mean takes) their own chi2 rejects, with p: a clause of the page."""
    from shearzone_graph.fits import P_REJECT

    bad = [e for e in params.get("size_exponents", [])
           if e["x"] <= x_max + 1e-9 and e.get("p") is not None and e["p"] < P_REJECT]
    if not bad:
        return "every line fit at fixed H/R_s is accepted by its own chi2"
    xs = " and ".join(f"{e['x']:g}" for e in bad)
    ps = " and ".join(f"{e['p']:.2g}" for e in bad)
    return (f"the line {'fits' if len(bad) > 1 else 'fit'} at H/R_s = {xs} "
            f"{'are' if len(bad) > 1 else 'is'} rejected by {'their' if len(bad) > 1 else 'its'} "
            f"own chi2 as well, p = {ps}, and enter{'' if len(bad) > 1 else 's'} the mean with "
            "scaled errors")


def calibration_facts(folder: Path | None = None) -> dict:
    """The single-run calibration ratios of docs/accuracy.md (estimator ``single``: every run)."""
    t = read_table(Path(folder or ACCURACY) / "calibration.csv")
    s = t[t["estimator"] == "single"]
    top = s.loc[s["ratio"].idxmax()]
    tr = s[s["label"].str.startswith("transition")]
    return {"single_min": float(s["ratio"].min()), "single_max": float(s["ratio"].max()),
            "single_max_label": str(top["label"]), "single_max_obs": str(top["observable"]),
            "single_max_rs": int(top["split_radius"]), "single_max_bands": int(top["bands"]),
            "bands_min": int(s["bands"].min()), "bands_max": int(s["bands"].max()),
            "transition_min": float(tr["ratio"].min()), "transition_max": float(tr["ratio"].max()),
            "transition_rs": int(tr["split_radius"].iloc[0]),
            # a "contradicted" beyond this many total errors stays one with errors single_max larger
            "survives": K_SIGMA * float(s["ratio"].max()),
            "transition_bands": int(tr["bands"].iloc[0])}


RERUN = ("fig1", "variants", "fig2", "claim_path_refresh")


def _g(v) -> str:
    return f"{v:g}"


def runs_facts(records: dict) -> dict:
    """How the numbers were made: the reruns' totals, Fig. 4's grid, the forms' run lengths."""
    from .common import REGISTRY
    from .entries import FULL_BANDS

    rr = [records[n] for n in RERUN if n in records]
    out = {"rerun_runs": sum(int(r["runs"]) for r in rr),
           "rerun_bands": sum(int(r["bands_total"]) for r in rr),
           "rerun_compute_s": sum(float(r["compute_s"]) for r in rr),
           "bands_per_rs": FULL_BANDS[0], "bands_lo": FULL_BANDS[1], "bands_hi": FULL_BANDS[2]}
    if "fig4" in records:
        g = records["fig4"]["parameters"]
        parts = [f"H/R_s = {', '.join(map(_g, g['ratios']))} at R_s = "
                 f"{', '.join(map(str, g['rss']))}"]
        by_x = {}
        for rs, xs in g.get("extra", []):
            by_x.setdefault(tuple(xs), []).append(rs)
        parts += [f"{' and '.join(map(_g, xs))} at {', '.join(map(str, rss))}"
                  for xs, rss in by_x.items()]
        out["fig4_grid"] = "; ".join(parts)
    quick = [p for e in REGISTRY.values() for p in e.build("quick")]
    out["quick_rs_max"] = max(p.scene.split_radius for p in quick)
    out["quick_bands_min"] = min(p.bands for p in quick)
    out["quick_bands_max"] = max(p.bands for p in quick)
    if "fig3" in records:
        out["fig3_rs_max"] = int(read_table(Path(DOCS) / "fig3.csv")["split_radius"].max())
    return out


def family(rec: dict, text: str) -> str:
    """A family of claims (one per H/R_s, the claim names ``H/R_s=x``) summarised by verdict:
    "reproduced at H/R_s = 0.1-0.6 (2.1 to 11.4 total errors); unresolved at 0.7 (+0.011 ±
    0.025)": the values as the claims hold them."""
    import re

    cs = [c for c in rec["claims"] if text in c["claim"]]
    by = {}
    for c in cs:
        x = float(re.search(r"H/R_s=([0-9.]+)", c["claim"]).group(1))
        by.setdefault(c["verdict"], []).append((x, c))
    parts = []
    for v in ("reproduced", "contradicted", "unresolved", "not tested"):
        if v not in by:
            continue
        xs = sorted(by[v], key=lambda t: t[0])
        where = ", ".join(f"{x:g}" for x, _ in xs)
        if v == "reproduced":
            sig = [c["significance"] for _, c in xs if c.get("significance") is not None]
            parts.append(f"{v} at H/R_s = {where}" + (
                f" ({min(sig):.1f} to {max(sig):.1f} total errors)" if sig else ""))
        else:
            parts.append(f"{v} at H/R_s = {where} (" + ", ".join(
                f"{c['ours']:+.3g} ± {c['total_err']:.2g}" for _, c in xs
                if c.get("total_err") is not None) + ")")
    return "; ".join(parts)


def table_facts(records: dict) -> dict:
    """The verdict table's current column, where it summarises a family of claims."""
    out = {}
    if "fig2" in records:
        out["fig2_disorder"] = family(records["fig2"], "more disorder lowers R_c")
        out["fig2_size"] = family(records["fig2"], "R_s does not matter")
    return out


def profile_facts() -> dict:
    """The erf and half-Gaussian study (validation/profile_fit.csv): its readings, the
    axis scenes too close to the bottom, the half-Gaussian's deviation per R_s."""
    from . import profile_fit

    t = profile_fit.read()
    ax = t[t["profile"] == "axis"]
    near = ax.drop(profile_fit.away(ax).index)
    half = ax[ax["fill_height"] == ax["split_radius"]].sort_values("split_radius")
    return {"good": profile_fit.GOOD, "away": profile_fit.AWAY, "half_rs": profile_fit.HALF_RS,
            "axis_near_max": float(near["max_dev"].max()) if len(near) else float("nan"),
            "half_text": ", ".join(f"{r.half_gauss_dev:.3f} at R_s = {int(r.split_radius)}"
                                   for r in half.itertuples())
            + " (the erf: " + ", ".join(f"{r.max_dev:.3f}" for r in half.itertuples()) + ")"}


def facts(records: dict, src: Path, accuracy: Path | None = None) -> dict:
    """Every derived number of the page, by section."""
    out = {"calibration": calibration_facts(accuracy), "runs": runs_facts(records),
           "table": table_facts(records), "profiles": profile_facts()}
    if "fig5" in records:
        out["fig5"] = fig5_facts(src, records["fig5"])
    if "fig3" in records:
        out["fig3"] = fig3_facts(src, records["fig3"])
    return out
