"""The paper's figures and claims, one entry each (see common.py for the machinery).

Each entry states its grid for the ``quick`` form (CI) and the ``full`` form
(the paper's sizes, as far as this machine allows). Every claim is graded by one
rule (``common.grade``): ours reproduces the paper's number if it lies within
``K_SIGMA`` total errors of it; the total error combines the statistical error
with the systematic errors that the entry measures for that claim. Each
``analyse`` works from the table it writes as CSV (plus, optionally, the
ensemble arrays for maps), so the committed CSV regrades every claim
(``python -m validation.regrade``) and a test recomputes the published table.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from shearzone_graph import Scene
from shearzone_graph.fits import FitQuality, fit_quality

from . import continuum_table, lattice_limit, profile_fit
from .schema import read_table
from .common import (K_SIGMA, Claim, LazyModule, Point, entry, grade, grade_apart,
                     grade_exceeds,
                     not_tested, pd, total_error)


def _agg() -> None:
    import matplotlib

    matplotlib.use("Agg")


plt = LazyModule("matplotlib.pyplot", before=_agg)
special = LazyModule("scipy.special")

DEFAULT = dict(stencil=8, paths="free", cost_rule="midpoint", refresh="nn")
# Resampling: fixed generator seeds per entry, so a regrade reproduces every number.
N_BOOT = 1000
# A resampling confidence that corresponds to K_SIGMA one-sided standard errors.
CONFIDENCE = 0.5 * math.erfc(-K_SIGMA / math.sqrt(2.0))   # the normal CDF at K_SIGMA


#: The full form's run length: ``FULL_BANDS[0]`` R_s bands within [FULL_BANDS[1], FULL_BANDS[2]].
FULL_BANDS = (20, 3000, 12000)


def full_bands(rs):
    """Bands for the full form: the transient (MSER burn-in) grew to ~1400 bands at R_s = 300
    in 3000-band runs, so the run length grows with the lattice: 20 R_s, within [3000, 12000]."""
    per, lo, hi = FULL_BANDS
    return int(max(lo, min(hi, per * rs)))


def scene(rs, ratio, alpha, **kw):
    """The scene at ``H = ratio * R_s`` exactly: a grid whose H/R_s is not an integer H refuses.

    (Rounding H gave a different H/R_s at each R_s, so claims grouped by H/R_s lost sizes.)
    """
    H = ratio * rs
    if abs(H - round(H)) > 1e-9 or round(H) < 1:
        raise ValueError(f"H/R_s = {ratio:g} at R_s = {rs} gives H = {H:g}, not a positive "
                         "integer: choose sizes for which every H/R_s of the grid is exact")
    d = dict(DEFAULT)
    d.update(kw)
    return Scene(split_radius=int(rs), fill_height=int(round(H)), disorder=float(alpha), **d)


def rounded_scene(rs, ratio, alpha, **kw):
    """The scene at ``H = round(ratio * R_s)`` (Fig. 5, whose sizes are fitted one by one)."""
    d = dict(DEFAULT)
    d.update(kw)
    return Scene(split_radius=int(rs), fill_height=max(1, int(round(ratio * rs))),
                 disorder=float(alpha), **d)


def unique_points(points):
    """Points in order with repeated scenes dropped (rounding can map two H/R_s to one H)."""
    seen, out = set(), []
    for p in points:
        if p.scene not in seen:
            seen.add(p.scene)
            out.append(p)
    return out


def _save(fig, outdir, name):
    """``outdir/name.png``; with ``outdir`` None (a regrade: the claims alone) nothing is drawn."""
    if outdir is None:
        plt.close(fig)
        return
    from matplotlib.ticker import NullFormatter

    for ax in fig.axes:   # log axes: label decades only, not every minor tick
        for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
            if scale == "log":
                axis.set_minor_formatter(NullFormatter())
    outdir.mkdir(parents=True, exist_ok=True)
    fig.savefig(outdir / f"{name}.png", dpi=120, bbox_inches="tight")
    plt.close(fig)


def _f(x):
    return float(x) if x is not None and np.isfinite(x) else float("nan")


def _xkey(x):
    return round(float(x), 6)


def _scaled_back(t, col, scaled, by="split_radius"):
    """Older committed tables hold only ``scaled = col / R_s``: restore ``col`` from it."""
    if col not in t and scaled in t:
        t[col] = t[scaled] * t[by]


def _present(t, cols):
    """The columns of ``cols`` that ``t`` has (older committed tables lack some)."""
    return [c for c in cols if c in t]


def _quality_cols(q: FitQuality) -> dict:
    """A fit's test as table columns: chi2/dof, dof, p and whether its error is scaled."""
    return dict(chi2_dof=q.chi2_dof, dof=q.dof, p=q.p, scaled=q.rejected)


def _by_x(df):
    """``df`` indexed by its H/R_s (rounded, so that equal ratios match)."""
    return df.set_index(df["x"].map(_xkey))


def weighted_slope(lx, ly, ey):
    """Weighted least-squares slope of ``ly`` on ``lx`` (errors ``ey`` of ``ly``) and its error."""
    slope, err, _ = weighted_line(lx, ly, ey)
    return slope, err


def weighted_line(lx, ly, ey) -> tuple[float, float, FitQuality]:
    """:func:`weighted_slope` and the line's :class:`FitQuality` (two parameters fitted).

    The error is the fit's own, ``1 / sqrt(S_xx)``, unscaled: the grade scales it by
    ``sqrt(chi2/dof)`` where the fit's chi^2 rejects it (``common.grade``).
    """
    lx, ly, ey = (np.asarray(a, dtype=float) for a in (lx, ly, ey))
    e = np.maximum(ey, 1e-12)
    w = 1.0 / e ** 2
    xm = np.sum(w * lx) / w.sum()
    ym = np.sum(w * ly) / w.sum()
    sxx = np.sum(w * (lx - xm) ** 2)
    slope = float(np.sum(w * (lx - xm) * ly) / sxx)
    q = fit_quality(ly - (ym + slope * (lx - xm)), e, 2)
    return slope, float(1.0 / np.sqrt(sxx)), q


# --------------------------------------------------------------------------- Fig. 1
FIG1 = {"quick": dict(rs=30, H=(18, 23, 30), alpha=0.43, bands=400, replicas=1),
        "full": dict(rs=150, H=(100, 115, 150), alpha=0.43, bands=1000, replicas=4)}


def fig1_build(form):
    g = FIG1[form]
    return [Point(Scene(split_radius=g["rs"], fill_height=H, disorder=g["alpha"]), g["bands"],
                  replicas=g["replicas"]) for H in g["H"]]


def fig1_analyse(form, table, arrays, outdir):
    g = FIG1[form]
    t = table.sort_values("fill_height").reset_index(drop=True)
    lo, mid, hi = t.iloc[0], t.iloc[len(t) // 2], t.iloc[-1]
    claims = [grade(f"Fig. 1: H = {int(lo['fill_height'])} gives an open zone (m = 1)", lo["m"],
                    lo["m_err"], 1.0),
              grade(f"Fig. 1: H = {int(hi['fill_height'])} gives a closed zone (m = 0)", hi["m"],
                    hi["m_err"], 0.0)]
    if len(t) > 2:
        claims.append(grade_exceeds(
            f"Fig. 1: H = {int(mid['fill_height'])} (H/R_s = {mid['fill_height'] / g['rs']:.2f}) lies "
            "in the transition: open and closed bands both occur", min(mid["m"], 1 - mid["m"]),
            mid["m_err"], 0.0, paper_label="0 < m < 1",
            detail=f"m = {mid['m']:.3f}; ours is min(m, 1 - m)"))
    else:
        claims.append(not_tested("Fig. 1: the middle panel (H = 115 at R_s = 150) lies in the "
                                 "transition", "0 < m < 1", "the table has no middle height"))
    if arrays is not None:
        fig, axes = plt.subplots(1, len(t), figsize=(5 * len(t), 4))
        order = np.argsort(table["fill_height"].to_numpy())
        for ax, i in zip(np.atleast_1d(axes), order):
            row, P = table.iloc[i], arrays[i]["occurrence"]
            with np.errstate(divide="ignore"):
                im = ax.imshow(np.log10(P.T), origin="lower", cmap="gray_r", aspect="equal",
                               vmin=-4, vmax=0)
            ax.set_title(f"R_s={g['rs']}, H={int(row['fill_height'])}; m={row['m']:.3f}")
            ax.set_xlabel("r")
            ax.set_ylabel("h")
        fig.colorbar(im, ax=axes, label="log10 P(r, h)")
        _save(fig, outdir, "fig1")
    cols = ["split_radius", "fill_height", "disorder", "m", "m_err", "bands", "burn_in",
            "wall_fraction"]
    return claims, t[_present(t, cols)], g


# --------------------------------------------------------------------------- Fig. 2
FIG2 = {"quick": dict(rs=30, ratios=(0.2, 0.4, 0.6), alphas=(0.0, 0.43, 0.5, 0.6), bands=300,
                      size_check=dict(rs=60, alpha=0.5), replicas=1),
        "full": dict(rs=90, ratios=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7),
                     alphas=(0.0, 0.43, 0.5, 0.6), bands=1500,
                     size_check=dict(rs=300, alpha=0.5, bands=3000), replicas=4)}


def fig2_build(form):
    g = FIG2[form]
    pts = [Point(scene(g["rs"], x, a), g["bands"], replicas=g["replicas"])
           for a in g["alphas"] for x in g["ratios"]]
    c = g["size_check"]
    pts += [Point(scene(c["rs"], x, c["alpha"]), c.get("bands", g["bands"]), replicas=g["replicas"])
            for x in g["ratios"]]
    return pts


def empirical_rc(x):
    return 1.0 - np.asarray(x) ** 2.5


def _rms_scores(t, rc):
    """RMS deviation from the empirical law over H/R_s <= 0.6, per alpha.

    ``rc``: R_c/R_s of the rows of ``t``, shape ``(n,)`` or ``(resamples, n)``.
    """
    rc = np.atleast_2d(rc)
    ok = ((t["surface_status"] == "ok") & (t["x"] <= 0.6 + 1e-9)).to_numpy()
    dev = rc - empirical_rc(t["x"].to_numpy())
    out = {}
    for a in sorted(t["disorder"].unique()):
        sel = ok & (t["disorder"] == a).to_numpy()
        out[a] = (np.sqrt(np.mean(dev[:, sel] ** 2, axis=1)) if sel.any()
                  else np.full(len(rc), np.nan))
    return out


def fig2_analyse(form, table, arrays, outdir):
    g = FIG2[form]
    rs = g["rs"]
    t = table.copy()
    t["x"] = t["fill_height"] / t["split_radius"]
    _scaled_back(t, "R_c", "Rc_over_Rs")
    _scaled_back(t, "R_c_err", "Rc_err")
    t["Rc_over_Rs"] = t["R_c"] / t["split_radius"]
    t["Rc_err"] = t["R_c_err"] / t["split_radius"]
    main = t[t["split_radius"] == rs].reset_index(drop=True)
    big = _by_x(t[t["split_radius"] == g["size_check"]["rs"]])
    ref = _by_x(main[main["disorder"] == g["size_check"]["alpha"]])
    claims = []
    # R_s has no effect once R_s >> 10: R_c/R_s at the larger size minus at R_s, per H/R_s
    shift = {}
    for x in ref.index:
        if x in big.index:
            d = float(big.loc[x, "Rc_over_Rs"] - ref.loc[x, "Rc_over_Rs"])
            e = float(np.hypot(big.loc[x, "Rc_err"], ref.loc[x, "Rc_err"]))
            shift[x] = d
            claims.append(grade(f"Fig. 2: R_s does not matter: R_c/R_s(R_s={g['size_check']['rs']}) "
                                f"- R_c/R_s(R_s={rs}) at H/R_s={x:g}, alpha={g['size_check']['alpha']:g}",
                                d, e, 0.0))
    if not shift:
        claims.append(not_tested(f"Fig. 2: R_s does not matter (R_s = {g['size_check']['rs']} "
                                 f"against {rs})", 0.0, "the table has no larger size"))
    # the best alpha, with a resampling confidence: each R_c/R_s drawn within its error,
    # plus the finite-size shift measured above (coherent over alphas and H/R_s)
    rc0 = main["Rc_over_Rs"].to_numpy()
    er0 = main["Rc_err"].fillna(0.0).to_numpy()
    fs = np.array([shift.get(_xkey(x), 0.0) for x in main["x"]])
    scores = {a: float(v[0]) for a, v in _rms_scores(main, rc0).items()}
    rng = np.random.default_rng(2)
    rc = (rc0 + rng.normal(0.0, 1.0, (N_BOOT, len(rc0))) * er0
          + rng.normal(0.0, 1.0, (N_BOOT, 1)) * fs)
    res = _rms_scores(main, rc)
    alphas = list(res)
    S = np.column_stack([np.where(np.isfinite(res[a]), res[a], np.inf) for a in alphas])
    best = np.array(alphas)[np.argmin(S, axis=1)]
    wins = {a: int(np.sum(best == a)) for a in alphas}
    pair = int(np.sum(np.isin(best, (0.43, 0.5))))
    conf = {a: w / N_BOOT for a, w in wins.items()}
    detail = ("RMS deviation of R_c/R_s from the law, H/R_s <= 0.6: " + ", ".join(
        f"alpha={a:g}: {v:.4f}" for a, v in scores.items()) + "; fraction of resamples in which "
        "each alpha is best: " + ", ".join(f"{a:g}: {c:.2f}" for a, c in conf.items()) +
        f" (R_c/R_s resampled within its error and the finite-size shift to R_s = "
        f"{g['size_check']['rs']})")
    tol = f"best in at least {CONFIDENCE:.3f} of resamples ({K_SIGMA:g} one-sided sigma)"
    p05 = conf.get(0.5, 0.0)
    v, why = best_of(conf, 0.5)
    claims.append(Claim("Fig. 2: alpha = 0.5 matches 1 - R_c/R_s = (H/R_s)^2.5 best (of 0, 0.43, "
                        "0.5, 0.6)", 0.5, p05, float("nan"), tol, v,
                        detail="; ".join(t for t in (why, detail) if t)))
    pc = pair / N_BOOT
    v, why = best_of({"0.43 or 0.5": pc, "0 or 0.6": 1 - pc}, "0.43 or 0.5")
    claims.append(Claim("Fig. 2: alpha ~ 0.5 (0.43 or 0.5) matches the law better than 0 and 0.6",
                        "0.43-0.5", pc, float("nan"), tol, v,
                        detail="; ".join(t for t in (why, "ours: fraction of resamples in "
                                                     "which 0.43 or 0.5 is best") if t)))
    # more disorder lowers R_c, per H/R_s
    a0 = _by_x(main[main["disorder"] == 0.0])
    a6 = _by_x(main[main["disorder"] == 0.6])
    for x in a0.index.intersection(a6.index):
        d = float(a6.loc[x, "Rc_over_Rs"] - a0.loc[x, "Rc_over_Rs"])
        e = float(np.hypot(a6.loc[x, "Rc_err"], a0.loc[x, "Rc_err"]))
        claims.append(grade_exceeds(f"Fig. 2: more disorder lowers R_c: R_c/R_s(alpha=0.6) - "
                                    f"R_c/R_s(alpha=0) at H/R_s={x:g}", d, e, 0.0))
    # the ordering over all four alphas, per H/R_s: R_c/R_s rises with alpha at every
    # neighbouring pair; graded on the least resolved pair
    alphas = sorted(main["disorder"].unique())
    by_a = {a: _by_x(main[main["disorder"] == a]) for a in alphas}
    common = sorted(set.intersection(*(set(v.index) for v in by_a.values()))) if alphas else []
    for x in common:
        steps = []
        for lo_a, hi_a in zip(alphas, alphas[1:]):
            d = float(by_a[hi_a].loc[x, "Rc_over_Rs"] - by_a[lo_a].loc[x, "Rc_over_Rs"])
            e = float(np.hypot(by_a[hi_a].loc[x, "Rc_err"], by_a[lo_a].loc[x, "Rc_err"]))
            steps.append((d / e if e > 0 else np.inf, d, e, lo_a, hi_a))
        z, d, e, lo_a, hi_a = min(steps)
        claims.append(grade_exceeds(
            f"Fig. 2: R_c is ordered by alpha ({', '.join(f'{a:g}' for a in alphas)}) at "
            f"H/R_s={x:g}: the least resolved step", d, e, 0.0,
            detail=f"ours: R_c/R_s(alpha={hi_a:g}) - R_c/R_s(alpha={lo_a:g}); every step: " +
            ", ".join(f"{b:g}-{a:g}: {dd:+.4f} ({zz:+.1f} sigma)"
                      for zz, dd, ee, a, b in steps)))
    claims.append(not_tested("Fig. 2: the continuum overestimates the experiment's R_c above "
                             "H/R_s ~ 0.25", "experiment", OUT_OF_SCOPE))
    # log-log slope at the two smallest H/R_s against 2.5 (the paper: deviates slightly)
    sub = main[main["disorder"] == 0.5].sort_values("x")
    y = 1 - sub["Rc_over_Rs"].to_numpy()
    ey = sub["Rc_err"].to_numpy()
    x = sub["x"].to_numpy()
    if len(sub) >= 2 and y[0] > 0 and y[1] > 0:
        dl = np.log(x[1] / x[0])
        sl = float(np.log(y[1] / y[0]) / dl)
        se = float(np.hypot(ey[0] / y[0], ey[1] / y[1]) / dl)
        claims.append(grade_exceeds(f"Fig. 2 inset: log-log slope of 1 - R_c/R_s at H/R_s = "
                                    f"{x[0]:g}, {x[1]:g}, alpha = 0.5, lies below 2.5 (the paper: "
                                    "deviates slightly from the power law)", sl, se, 2.5,
                                    below=True,
                                    detail="continuum small-H law: 1 - R_c/R_s = x^2/2 + x^4/4"))
    cont = continuum_table.curves()
    cont = cont[cont["H_over_Rs"] <= 0.74]
    xs = cont["H_over_Rs"].to_numpy()
    fig, (ax, ins) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax.plot(cont["H_over_Rs"], cont["Rc_over_Rs"], "k-", label="continuum (alpha = 1)")
    ax.plot(xs, empirical_rc(xs), "k--", label="1 - (H/R_s)^2.5")
    for (a, r), sub in t.groupby(["disorder", "split_radius"]):
        lab = f"alpha = {a:g}" + ("" if r == rs else f", R_s = {r}")
        mk = "o" if r == rs else "s"
        ax.errorbar(sub["x"], sub["Rc_over_Rs"], sub["Rc_err"], fmt=mk, ms=4, capsize=2, label=lab)
        ins.errorbar(sub["x"], 1 - sub["Rc_over_Rs"], sub["Rc_err"], fmt=mk, ms=4, capsize=2)
    ins.plot(cont["H_over_Rs"], 1 - cont["Rc_over_Rs"], "k-")
    ins.plot(xs, xs ** 2.5, "k--")
    ins.set_xscale("log")
    ins.set_yscale("log")
    ins.set_xlabel("H/R_s")
    ins.set_ylabel("1 - R_c/R_s")
    ax.set_xlabel("H/R_s")
    ax.set_ylabel("R_c/R_s")
    ax.set_title(f"surface position, R_s = {rs}")
    ax.legend(fontsize=7)
    _save(fig, outdir, "fig2")
    cols = ["disorder", "split_radius", "fill_height", "x", "R_c", "R_c_err", "Rc_over_Rs",
            "Rc_err", "W", "W_err", "surface_status", "m", "bands", "burn_in", "tau_end_r",
            "wall_fraction"]
    return claims, t[_present(t, cols)], dict(g, rms_deviation=scores, best_alpha_confidence=conf)


# --------------------------------------------------------------------------- Fig. 3
FIG3 = {"quick": dict(sets=((0.43, (20, 40)), (0.0, (40,))), ratios=(0.2, 0.35, 0.5), bands=400,
                      replicas=1),
        "full": dict(sets=((0.43, (90, 150, 300, 600, 1200)), (0.0, (150, 300))),
                     ratios=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7), bands=None, replicas=1,
                     replicas_at={1200: 3})}
# Fit ranges of the exponent beta (W ~ H^beta): the claim's range and the two alternatives
# whose spread is the fit-range systematic.
BETA_RANGE = (0.0, 0.5)
BETA_ALTERNATIVES = ((0.0, 0.4), (0.2, 0.5))
# the obvious alternative to the paper's beta = 2/3: a diffusive width, W ~ H^(1/2)
BETA_ALTERNATIVE = {"beta (diffusive width)": 0.5}
# the alternative to "the collapse breaks" and "W_c deviates from R_s^(2/3)": no break
NO_BREAK = "k = 2/3 (no break)"


def fig3_build(form):
    g = FIG3[form]
    reps = g.get("replicas_at", {})
    return [Point(scene(rs, x, a), g["bands"] or full_bands(rs),
                  replicas=reps.get(rs, g["replicas"]))
            for a, rss in g["sets"] for rs in rss for x in g["ratios"]]


def _beta(sub, lo, hi):
    ok = ((sub["surface_status"] == "ok") & (sub["x"] >= lo - 1e-9) & (sub["x"] <= hi + 1e-9)
          & np.isfinite(sub["W"]) & np.isfinite(sub["W_err"]))
    if ok.sum() < 3:
        return float("nan"), float("nan"), FitQuality.of(float("nan"), 0)
    return weighted_line(np.log(sub["fill_height"][ok]), np.log(sub["W"][ok]),
                         (sub["W_err"] / sub["W"])[ok])


OUT_OF_SCOPE = ("out of scope: the paper compares the continuum with experiment; this project "
                "models the lattice and the continuum, no experiment")


def best_of(conf: dict, who) -> tuple[str, str]:
    """The verdict of "``who`` is best" from the fraction of resamples each candidate wins.

    Reproduced when ``who`` wins at least ``CONFIDENCE`` of them, contradicted when another
    does, unresolved otherwise (no candidate wins that often: longer runs would decide).
    """
    if conf.get(who, 0.0) >= CONFIDENCE:
        return "reproduced", ""
    other = [k for k, c in conf.items() if k != who and c >= CONFIDENCE]
    if other:
        return "contradicted", f"contradicted: {other[0]} is best in {conf[other[0]]:.2f} of resamples"
    return "unresolved", (f"unresolved: no candidate is best in {CONFIDENCE:.3f} of resamples; "
                          "smaller errors (more bands or replicas) would decide it")


def no_criterion(claim: str, paper, ours: float, detail: str) -> Claim:
    """A claim whose number is measured but which names no scale to grade it by."""
    return Claim(claim, paper, float(ours), float("nan"), "the paper names no scale",
                 "unresolved", detail="unresolved: the paper names no scale to grade "
                 "against, and a stated scale would decide it; " + detail)


def size_exponent(sub, value, err):
    """Exponent k of ``value ~ R_s^k`` over the sizes in ``sub`` (weighted), its error and the
    line's :class:`FitQuality` (no degree of freedom with two sizes)."""
    ok = np.isfinite(sub[value]) & np.isfinite(sub[err]) & (sub[err] > 0)
    if ok.sum() < 2:
        return float("nan"), float("nan"), FitQuality.of(float("nan"), 0)
    return weighted_line(np.log(sub["split_radius"][ok]), np.log(sub[value][ok]),
                         (sub[err] / sub[value])[ok])


def fig3_analyse(form, table, arrays, outdir):
    g = FIG3[form]
    t = table.copy()
    t["x"] = t["fill_height"] / t["split_radius"]
    t["W_scaled"] = t["W"] / t["split_radius"] ** (2 / 3)
    t["W_scaled_err"] = t["W_err"] / t["split_radius"] ** (2 / 3)
    claims, expo = [], []
    for (a, rs), sub in t.groupby(["disorder", "split_radius"]):
        b, be, bq = _beta(sub, *BETA_RANGE)
        alt = [_beta(sub, *r)[0] for r in BETA_ALTERNATIVES]
        syst = float(np.nanmax(np.abs(np.array(alt) - b))) if np.isfinite(alt).any() else np.nan
        expo.append(dict(disorder=a, split_radius=rs, beta=b, beta_err=be * bq.scale,
                         fit_range=syst, **_quality_cols(bq)))
        claims.append(grade(f"Fig. 3: W ~ H^beta, beta close to 2/3 (alpha={a:g}, R_s={rs}, "
                            f"H/R_s <= {BETA_RANGE[1]:g})", b, be, 2 / 3,
                            {"fit range": syst}, fit=bq, alternatives=BETA_ALTERNATIVE))
    # collapse of W/R_s^(2/3) at alpha = 0.43: W ~ R_s^k at fixed H/R_s, k = 2/3 if it collapses
    col = t[(t["disorder"] == 0.43) & (t["surface_status"] == "ok")]
    ks, quality = [], {}
    for x, sub in col.groupby(col["x"].map(_xkey)):
        if sub["split_radius"].nunique() < 3:
            continue
        k, ke, kq = size_exponent(sub, "W", "W_err")
        big = sub[sub["split_radius"] > sub["split_radius"].min()]
        k2 = size_exponent(big, "W", "W_err")[0]
        # the local exponent between the two largest sizes: does k drift towards 2/3?
        kl, kle, _ = size_exponent(sub[sub["split_radius"] >= sorted(sub["split_radius"])[-2]],
                                   "W", "W_err")
        quality[x] = kq
        # k_err: scaled by sqrt(chi2/dof) where the line's chi^2 rejects it
        ks.append(dict(x=x, k=k, k_err=ke * kq.scale, k_err_unscaled=ke, **_quality_cols(kq),
                       fit_range=abs(k2 - k) if np.isfinite(k2) else np.nan,
                       sizes=",".join(str(int(r)) for r in sorted(sub["split_radius"])),
                       k_largest=kl, k_largest_err=kle,
                       largest=",".join(str(int(r)) for r in sorted(sub["split_radius"])[-2:])))
    K = pd.DataFrame(ks)
    if len(K):
        inner = K[K["x"] <= 0.5 + 1e-9]
        w = 1 / inner["k_err"] ** 2
        kbar = float(np.sum(w * inner["k"]) / w.sum())
        kerr = float(1 / np.sqrt(w.sum()))
        mean_q = fit_quality(inner["k"] - kbar, inner["k_err"], 1)   # the weighted mean's test
        chi2 = mean_q.chi2_dof
        fr = float(np.nanmean(inner["fit_range"]))
        wl = 1 / inner["k_largest_err"] ** 2
        kl_bar = float(np.sum(wl * inner["k_largest"]) / wl.sum())
        kl_err = float(1 / np.sqrt(wl.sum()))
        largest = ", ".join(sorted(set(inner["largest"])))
        claims.append(grade("Fig. 3: W/R_s^(2/3) collapses over R_s at alpha = 0.43: W ~ R_s^k "
                            "with k = 2/3 at fixed H/R_s <= 0.5", kbar, kerr, 2 / 3,
                            {"size range": fr}, fit=mean_q,
                            detail=f"weighted mean of k over H/R_s; chi2/dof of k about it "
                            f"{chi2:.1f}; per H/R_s: " + ", ".join(
                                f"{r.x:g}: {r.k:.3f}+-{r.k_err:.3f}" for r in K.itertuples())
                            + f"; size range: k without the smallest R_s; the two largest "
                            f"sizes only (R_s = {largest}): k = {kl_bar:.3f}+-{kl_err:.3f}"))
        for r in K[K["x"] > 0.6 + 1e-9].itertuples():
            claims.append(grade_apart(f"Fig. 3: the collapse breaks near H/R_s = 0.7: k at "
                                      f"H/R_s={r.x:g} differs from 2/3", r.k,
                                      r.k_err_unscaled, 2 / 3, NO_BREAK,
                                      {"size range": r.fit_range}, fit=quality[r.x],
                                      detail=f"ours is k, graded on |k - 2/3| > {K_SIGMA:g} x "
                                      "total error"))
    # the alpha = 0 curves: the same collapse, W ~ R_s^k at fixed H/R_s <= 0.5
    c0 = t[(t["disorder"] == 0.0) & (t["surface_status"] == "ok") & (t["x"] <= 0.5 + 1e-9)]
    k0 = []
    for x, sub in c0.groupby(c0["x"].map(_xkey)):
        if sub["split_radius"].nunique() >= 2:
            k, ke, _ = size_exponent(sub, "W", "W_err")
            if np.isfinite(k) and np.isfinite(ke) and ke > 0:
                k0.append((x, k, ke))
    if k0:
        w0 = np.array([1 / e ** 2 for _, _, e in k0])
        kb0 = float(np.sum(w0 * np.array([k for _, k, _ in k0])) / w0.sum())
        q0 = fit_quality(np.array([k for _, k, _ in k0]) - kb0, np.array([e for _, _, e in k0]), 1)
        sizes0 = ", ".join(str(int(r)) for r in sorted(c0["split_radius"].unique()))
        claims.append(grade("Fig. 3: the alpha = 0 curves collapse too: W ~ R_s^k with k = 2/3 "
                            "at fixed H/R_s <= 0.5", kb0, float(1 / np.sqrt(w0.sum())), 2 / 3,
                            fit=q0, undecided="two sizes (R_s = " + sizes0 + "): each k runs "
                            "through two points, with no size-range systematic"
                            if c0["split_radius"].nunique() == 2 else "",
                            detail="weighted mean of k over H/R_s; per H/R_s: " + ", ".join(
                                f"{x:g}: {k:.3f}+-{e:.3f}" for x, k, e in k0)))
    # the mechanism offered for the loss of collapse near 0.7: W comparable to R_c
    near = t[(t["disorder"] == 0.43) & (t["x"].map(_xkey) == _xkey(0.7))].sort_values(
        "split_radius")
    if len(near):
        ratio = near["W"] / near["R_c"]
        top = near.iloc[-1]
        claims.append(grade_exceeds(
            f"Fig. 3: the collapse breaks because W becomes comparable to R_c (H/R_s=0.7, "
            f"R_s={int(top['split_radius'])})", float(top["W"] / top["R_c"]),
            float(top["W_err"] / top["R_c"]), 0.5,
            detail="ours: W/R_c; 'comparable' read as W/R_c > 1/2; W/R_c per R_s: " + ", ".join(
                f"{int(r)}: {v:.3f}" for r, v in zip(near["split_radius"], ratio))
            + " (falling with R_s: the zone narrows against R_c as the lattice grows)"))
    claims += _erf_claims("surface")
    # alpha = 0 wider than alpha = 0.43 at the same R_s
    for rs in sorted(set(t[t["disorder"] == 0.0]["split_radius"])
                     & set(t[t["disorder"] == 0.43]["split_radius"])):
        a0 = t[(t["disorder"] == 0.0) & (t["split_radius"] == rs)].set_index("fill_height")
        a4 = t[(t["disorder"] == 0.43) & (t["split_radius"] == rs)].set_index("fill_height")
        c = a0.index.intersection(a4.index)
        q = (a0.loc[c, "W"] / a4.loc[c, "W"]).to_numpy()
        qe = q * np.hypot(a0.loc[c, "W_err"] / a0.loc[c, "W"], a4.loc[c, "W_err"] / a4.loc[c, "W"])
        ok = np.isfinite(q) & np.isfinite(qe)
        r = float(np.mean(q[ok]))
        re = float(np.sqrt(np.sum(qe[ok] ** 2)) / ok.sum())
        claims.append(grade_exceeds(f"Fig. 3: smaller alpha gives wider zones: W(alpha=0)/"
                                    f"W(alpha=0.43), R_s={rs}, mean over H/R_s", r, re, 1.0))
    fig, ax = plt.subplots(figsize=(6, 4.5))
    xs = np.linspace(0.05, 0.75, 50)
    ax.plot(xs, xs ** (2 / 3), "k-", label="(H/R_s)^(2/3)")
    for (a, rs), sub in t.groupby(["disorder", "split_radius"]):
        ax.errorbar(sub["x"], sub["W_scaled"], sub["W_scaled_err"], fmt="o-", ms=4, capsize=2,
                    label=f"alpha={a:g}, R_s={rs}")
    ax.set_xlabel("H/R_s")
    ax.set_ylabel("W / R_s^(2/3)")
    ax.set_yscale("log")
    ax.set_xscale("log")
    ax.legend(fontsize=7)
    _save(fig, outdir, "fig3")
    cols = ["disorder", "split_radius", "fill_height", "x", "W", "W_err", "W_scaled",
            "W_scaled_err", "surface_status", "R_c", "bands", "burn_in", "tau_end_r", "replicas",
            "W_within_err", "wall_fraction"]
    collapse = (dict(k=kbar, k_err=kerr * mean_q.scale, k_err_unscaled=kerr, chi2_dof=chi2,
                     p=mean_q.p, scaled=mean_q.rejected, k_largest=kl_bar,
                     k_largest_err=kl_err, largest=largest) if len(K) else {})
    return claims, t[_present(t, cols)], dict(g, exponents=expo, size_exponents=K.to_dict("records"),
                                               collapse=collapse)


# --------------------------------------------------------------------------- Fig. 4
FIG4 = {"quick": dict(rss=(20, 40), ratios=(1.0, 1.5), alpha=0.43, bands=400, replicas=1),
        "full": dict(rss=(90, 150, 300), ratios=(0.8, 1.0, 1.2, 1.5, 2.0), alpha=0.43,
                     bands=None, extra=((90, (2.5,)), (150, (2.5,)), (600, (1.0, 1.5)),
                                        # near the transition: H = 0.75 R_s exact at each size
                                        (100, (0.75,)), (200, (0.75,)), (400, (0.75,))),
                     replicas=1)}
# beyond this H/R_s the paper says h_top lies above the continuum (zones touch the bottom)
FIG4_ABOVE = 2.0
# below this H/R_s (down to the transition, about 0.7) the paper says W_c and h_top deviate
# from the expected behaviour (the continuum's h_top, W_c ~ R_s^(2/3)): a boundary effect
FIG4_NEAR = 0.8


def fig4_build(form):
    g = FIG4[form]
    pts = [(rs, x) for rs in g["rss"] for x in g["ratios"]]
    pts += [(rs, x) for rs, xs in g.get("extra", ()) for x in xs]
    return [Point(scene(rs, x, g["alpha"]), g["bands"] or full_bands(rs), replicas=g["replicas"])
            for rs, x in pts]


def _gap_over_width(row) -> float:
    """``(H - h_top) / W_c``: below about 1 the zone's width reaches the surface."""
    return (_f(row["fill_height"]) - _f(row["h_top"])) / _f(row["W_c"])


def _lattice_row(lat, row, stencil):
    hit = lat[(lat["stencil"] == stencil) & (lat["split_radius"] == int(row["split_radius"]))
              & (lat["fill_height"] == int(row["fill_height"]))]
    return None if hit.empty else hit.iloc[0]


def _lattice_share(row, c, lat) -> str:
    """The part of h_top's deviation from the continuum that the alpha = 1 lattice's own bias
    (lattice - continuum, same R_s, H and stencil) accounts for."""
    d = _f(row["htop_over_Rs"]) - c
    parts = []
    for st in lattice_limit.STENCILS:
        r = _lattice_row(lat, row, st)
        if r is None:
            continue
        if r["kind"] != "closed":
            parts.append(f"stencil {st}: the alpha = 1 band is open at this H")
            continue
        b = float(r["bias"])
        head = f"stencil {st}: alpha = 1 lattice {float(r['htop_over_Rs']):.4f}, bias {b:+.4f}"
        parts.append(head + (f" = {b / d:.0%} of the deviation {d:+.4f}" if b * d > 0 else
                             f", of the other sign than the deviation {d:+.4f}: it accounts "
                             "for none of it"))
    return ("; lattice bias at alpha = 1 (" + "; ".join(parts) + ")") if parts else ""


def _lattice_limit_claims(row, c, syst, lat) -> list:
    """h_top/R_s graded against the alpha = 1 lattice's own value (stencils 8 and 16)."""
    out = []
    x = _f(row["htop_over_Rs"])
    where = f"H/R_s={row['x']:g} (R_s={int(row['split_radius'])})"
    for st in lattice_limit.STENCILS:
        r = _lattice_row(lat, row, st)
        name = f"Fig. 4: h_top/R_s at the alpha = 1 lattice's own value, stencil {st}: {where}"
        if r is None:
            out.append(not_tested(name, "alpha = 1 lattice",
                                  "not in validation/lattice_limit.csv"))
        elif r["kind"] != "closed":
            out.append(not_tested(name, "alpha = 1 lattice",
                                  f"the stencil-{st} band at alpha = 1 is open at this H (end "
                                  f"r = {int(r['end_r'])}): that lattice has no h_top here"))
        else:
            out.append(grade(name, x, _f(row["htop_err"]), float(r["htop_over_Rs"]), syst,
                             paper_label=f"{float(r['htop_over_Rs']):.4f} (lattice)",
                             detail=f"continuum {c:.4f}; the alpha = 1 band ends at h = "
                                    f"{int(r['end_h'])} (validation/lattice_limit.csv)"))
    return out


def _fig4_shape_claims(t) -> list:
    """The closed zones' shape: they flatten with H, h_top/R_s collapses over R_s, and the
    zones touch the bottom beyond H/R_s = 2; the half-Gaussian fit is not implemented."""
    out = []
    ok = t[(t["axis_status"] == "ok") & (t["x"] >= FIG4_NEAR - 1e-9)]
    steps = []
    for rs, sub in ok.groupby("split_radius"):
        sub = sub.sort_values("x")
        h, e, x = (sub[c].to_numpy(float) for c in ("htop_over_Rs", "htop_err", "x"))
        for i in range(len(sub) - 1):
            d, de = h[i] - h[i + 1], float(np.hypot(e[i], e[i + 1]))
            steps.append((d / de if de > 0 else np.inf, d, de, int(rs), x[i], x[i + 1]))
    if steps:
        z, d, de, rs, x0, x1 = min(steps)
        out.append(grade_exceeds("Fig. 4: closed zones flatten as H grows: h_top/R_s falls with "
                                 "H/R_s at every R_s (the least resolved step)", d, de, 0.0,
                                 detail=f"ours: h_top/R_s at H/R_s={x0:g} minus at {x1:g}, "
                                 f"R_s = {rs}; {len(steps)} steps, the smallest "
                                 f"{z:+.1f} sigma (axis fits with status ok)"))
    pairs = []
    for x, sub in ok.groupby(ok["x"].map(_xkey)):
        sub = sub.sort_values("split_radius")
        if len(sub) >= 2:
            a, b = sub.iloc[-2], sub.iloc[-1]
            d = float(b["htop_over_Rs"] - a["htop_over_Rs"])
            de = float(np.hypot(a["htop_err"], b["htop_err"]))
            pairs.append((abs(d) / de if de > 0 else np.inf, d, de, x, int(a["split_radius"]),
                          int(b["split_radius"])))
    if pairs:
        z, d, de, x, r0, r1 = max(pairs)
        out.append(grade("Fig. 4: h_top/R_s collapses over R_s (the largest difference between "
                         "the two largest sizes at one H/R_s)", d, de, 0.0,
                         detail=f"ours: h_top/R_s(R_s={r1}) - h_top/R_s(R_s={r0}) at H/R_s={x:g}; "
                         "every H/R_s: " + ", ".join(f"{xx:g} ({a}->{b}): {dd:+.4f} = "
                                                     f"{zz:.1f} sigma"
                                                     for zz, dd, _, xx, a, b in pairs)))
    deep = t[(t["x"] > FIG4_ABOVE + 1e-9) & t["W_c"].notna()].sort_values("split_radius")
    if len(deep):
        r = deep.iloc[-1]
        gap = float((r["h_top"] - r["W_c"]) / r["split_radius"])
        ge = float(np.hypot(_f(r["h_top_err"]), _f(r["W_c_err"])) / r["split_radius"])
        out.append(grade_exceeds(f"Fig. 4: beyond H/R_s = {FIG4_ABOVE:g} the zones touch the "
                                 f"bottom: h_top < W_c at H/R_s={r['x']:g} "
                                 f"(R_s={int(r['split_radius'])})", gap, ge, 0.0, below=True,
                                 detail=f"ours: (h_top - W_c)/R_s; h_top = {r['h_top']:.2f}, "
                                 f"W_c = {r['W_c']:.2f}, h_top/W_c = "
                                 f"{r['h_top'] / r['W_c']:.2f} (read as: the bottom lies within "
                                 "one erf width of the zone's centre, where the strain rate is "
                                 "above 1/e of its peak)"))
    return out + _erf_claims("axis") + _half_gaussian_claims()


def _dev_text(rows) -> str:
    return ", ".join(f"H={int(r.fill_height)} (R_s={int(r.split_radius)}): {r.max_dev:.4f}"
                     for r in rows.itertuples())


def _erf_claims(kind: str) -> list:
    """The erf as "a very good fit" of the ``kind`` profile away from the boundaries, from
    validation/profile_fit.csv: its largest deviation below profile_fit.GOOD of Omega."""
    t = profile_fit.read()
    t = t[t["profile"] == kind]
    far, near = profile_fit.away(t), t.drop(profile_fit.away(t).index)
    where = ("Fig. 3: the erf describes the surface profile well away from the boundaries"
             if kind == "surface" else "Fig. 4: the erf describes the axis profile as well as "
             "the surface's where the zone is not too close to the boundaries")
    if far.empty:
        return [not_tested(where, "erf fits", "no scene of validation/profile_fit.csv lies "
                           f"{profile_fit.AWAY:g} widths from both ends")]
    top = far.loc[far["max_dev"].idxmax()]
    detail = (f"ours: the largest |omega - erf| over the profile of the scene where it is "
              f"largest, a fraction of Omega (replicas pooled; error: jackknife over "
              f"replicas); 'very good' read as below {profile_fit.GOOD:g}, 'away' as the centre "
              f"more than {profile_fit.AWAY:g} widths from both ends (validation/profile_fit.csv); "
              f"away: {_dev_text(far)}"
              + (f"; closer: {_dev_text(near)}" if len(near) else "")
              + f"; the erf is not exact: its chi2 rejects it at p = {far['p'].min():.2g} to "
              f"{far['p'].max():.2g} with {int(far['bands'].min())}-{int(far['bands'].max())} "
              "bands")
    return [grade_exceeds(where, float(top["max_dev"]), float(top["max_dev_err"]),
                          profile_fit.GOOD, below=True, detail=detail)]


def _half_gaussian_claims() -> list:
    """The half-Gaussian exp(-(h/w)^2) of the axis profile at H = R_s: it fails beyond
    R_s of about 30, and works well below (the same reading as the erf's)."""
    t = profile_fit.read()
    t = t[(t["profile"] == "axis") & (t["fill_height"] == t["split_radius"])].sort_values(
        "split_radius")
    if t.empty or "half_gauss_dev" not in t:
        return []
    per = ", ".join(f"R_s={int(r.split_radius)}: {r.half_gauss_dev:.3f} (erf {r.max_dev:.3f})"
                    for r in t.itertuples())
    detail = (f"ours: the largest |omega - exp(-(h/w)^2)| of the closest half-Gaussian at H = R_s, "
              f"a fraction of Omega; 'works well' read as below {profile_fit.GOOD:g}, as for the "
              f"erf (validation/profile_fit.csv); per R_s: {per}")
    out = []
    big = t[t["split_radius"] > profile_fit.HALF_RS]
    if len(big):
        r = big.iloc[0]
        out.append(grade_exceeds(f"Fig. 4: the half-Gaussian fit of the axis profile fails beyond "
                                 f"R_s of about {profile_fit.HALF_RS} (R_s={int(r['split_radius'])},"
                                 " H = R_s)", float(r["half_gauss_dev"]),
                                 float(r["half_gauss_dev_err"]), profile_fit.GOOD, detail=detail))
    small = t[t["split_radius"] <= profile_fit.HALF_RS]
    if len(small):
        r = small.loc[small["half_gauss_dev"].idxmax()]
        out.append(grade_exceeds(f"Fig. 4: the half-Gaussian fit of the axis profile works well "
                                 f"for R_s up to about {profile_fit.HALF_RS} with H <= R_s "
                                 f"(R_s={int(r['split_radius'])}, H = R_s)",
                                 float(r["half_gauss_dev"]), float(r["half_gauss_dev_err"]),
                                 profile_fit.GOOD, below=True, detail=detail))
    return out


def fig4_analyse(form, table, arrays, outdir):
    g = FIG4[form]
    t = table.copy()
    t["x"] = t["fill_height"] / t["split_radius"]
    _scaled_back(t, "h_top", "htop_over_Rs")
    _scaled_back(t, "h_top_err", "htop_err")
    t["htop_over_Rs"] = t["h_top"] / t["split_radius"]
    t["htop_err"] = t["h_top_err"] / t["split_radius"]
    t["Wc_scaled"] = t["W_c"] / t["split_radius"] ** (2 / 3)
    t["Wc_scaled_err"] = t["W_c_err"] / t["split_radius"] ** (2 / 3)
    # rows of older tables whose H was rounded (H/R_s not one of the grid's exact ratios)
    exact = t["x"].map(lambda x: any(abs(x - c) < 1e-9 for c in continuum_table.CLAIM_X))
    dropped = [f"R_s={int(r.split_radius)}, H={int(r.fill_height)}" for r in t[~exact].itertuples()]
    t = t[exact].reset_index(drop=True)
    g = dict(g, dropped_inexact_H=dropped) if dropped else g
    claims = []
    lat = lattice_limit.read()
    for x, sub in t.groupby(t["x"].map(_xkey)):
        sub = sub.sort_values("split_radius")
        row = sub.iloc[-1]
        c = continuum_table.at(x, "htop_over_Rs")
        fs = (abs(row["htop_over_Rs"] - sub.iloc[-2]["htop_over_Rs"]) if len(sub) > 1
              else float("nan"))
        syst = {f"finite size (R_s {int(sub.iloc[-2]['split_radius'])} -> "
                f"{int(row['split_radius'])})": fs} if len(sub) > 1 else {}
        detail = f"axis fit status {row['axis_status']}; continuum {c:.4f}"
        if x < FIG4_NEAR - 1e-9:
            claims.append(grade_exceeds(f"Fig. 4: near the transition h_top deviates from the "
                                        f"continuum: H/R_s={x:g} (R_s={int(row['split_radius'])})",
                                        abs(_f(row["htop_over_Rs"]) - c), _f(row["htop_err"]),
                                        0.0, syst, detail=detail + "; ours is |h_top/R_s - "
                                        f"continuum| (signed: {_f(row['htop_over_Rs']) - c:+.4f}); "
                                        f"(H - h_top)/W_c = {_gap_over_width(row):.2f}, "
                                        f"m = {_f(row['m']):.3f}",
                                        undecided="" if row["axis_status"] == "ok" else
                                        f"the axis fit ends at the boundary (status "
                                        f"{row['axis_status']}, m = {_f(row['m']):.2f}): h_top "
                                        "is where the fit stops, so its distance from the "
                                        "continuum is not a measured deviation"))
        elif x > FIG4_ABOVE:
            claims.append(grade_exceeds(f"Fig. 4: h_top/R_s lies above the continuum at "
                                        f"H/R_s={x:g} (R_s={int(row['split_radius'])})",
                                        _f(row["htop_over_Rs"]) - c, _f(row["htop_err"]), 0.0,
                                        syst, detail=detail + "; ours is h_top/R_s - continuum"))
        else:
            claims.append(grade(f"Fig. 4: h_top/R_s follows the continuum at H/R_s={x:g} "
                                f"(R_s={int(row['split_radius'])})", _f(row["htop_over_Rs"]),
                                _f(row["htop_err"]), c, syst,
                                detail=detail + _lattice_share(row, c, lat)))
        if x >= lattice_limit.MIN_X - 1e-9:
            claims += _lattice_limit_claims(row, c, syst, lat)
    claims += _fig4_shape_claims(t)
    if not (t["x"] > FIG4_ABOVE + 1e-9).any():
        claims.append(not_tested(f"Fig. 4: h_top/R_s lies above the continuum for H/R_s > "
                                 f"{FIG4_ABOVE:g} (zones touch the bottom)", "> continuum",
                                 f"the table has no H/R_s above {FIG4_ABOVE:g}"))
    if not (t["x"] < FIG4_NEAR - 1e-9).any():
        claims.append(not_tested("Fig. 4: W_c and h_top deviate from the expected behaviour for "
                                 "H/R_s between 0.7 and 0.8", "deviation",
                                 f"the table has no point below H/R_s = {FIG4_NEAR:g}"))
    # W_c ~ R_s^(2/3): exponent of W_c vs R_s at each H/R_s (weighted by the W_c errors)
    wc = []
    for x, sub in t.groupby(t["x"].map(_xkey)):
        # near the transition the zone reaches the surface, so the fits end at the boundary:
        # the deviation the paper names; those fits count there (and are said to)
        near = x < FIG4_NEAR - 1e-9
        sub = sub[sub["axis_status"].isin(("ok", "at_boundary") if near else ("ok",))]
        if sub["split_radius"].nunique() < 2:
            continue
        k, ke, kq = size_exponent(sub, "W_c", "W_c_err")
        big = sub[sub["split_radius"] > sub["split_radius"].min()]
        k2 = size_exponent(big, "W_c", "W_c_err")[0]
        sizes = ", ".join(str(int(r)) for r in sorted(sub["split_radius"]))
        wc.append(dict(x=x, k=k, k_err=ke * kq.scale, **_quality_cols(kq)))
        fr = {"size range": abs(k2 - k) if np.isfinite(k2) else np.nan}
        how = "weighted fit of ln W_c on ln R_s; size range: without the smallest R_s"
        two = ("two sizes: the line through them has no degree of freedom and no size-range "
               "systematic" if sub["split_radius"].nunique() == 2 else "")
        if near:
            gaps = ", ".join(f"R_s={int(r.split_radius)}: {_gap_over_width(r._asdict()):.2f}"
                             for r in sub.itertuples())
            claims.append(grade_apart(f"Fig. 4: near the transition W_c deviates from "
                                      f"R_s^(2/3): H/R_s={x:g} (R_s = {sizes})",
                                      k, ke, 2 / 3, NO_BREAK, fr, fit=kq, undecided=two,
                                      detail=f"ours is k, graded on |k - 2/3| > {K_SIGMA:g} x "
                                        f"total error; {how}; "
                                        "axis fits at the boundary included (status: "
                                        + ", ".join(sorted(set(sub["axis_status"])))
                                        + f"); (H - h_top)/W_c: {gaps}"))
        else:
            claims.append(grade(f"Fig. 4: W_c ~ R_s^(2/3) at H/R_s={x:g} (R_s = {sizes})", k, ke,
                                2 / 3, fr, detail=how, fit=kq, undecided=two))
    cont = continuum_table.curves()
    cont = cont[cont["H_over_Rs"] >= 0.75]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    a1.plot(cont["H_over_Rs"], cont["htop_over_Rs"], "k-", label="continuum")
    for rs, sub in t.groupby("split_radius"):
        a1.errorbar(sub["x"], sub["htop_over_Rs"], sub["htop_err"], fmt="o--", ms=4, capsize=2,
                    label=f"R_s={rs}")
        a2.errorbar(sub["x"], sub["Wc_scaled"], sub["Wc_scaled_err"], fmt="o--", ms=4, capsize=2,
                    label=f"R_s={rs}")
    a1.set_xlabel("H/R_s")
    a1.set_ylabel("h_top/R_s")
    a2.set_xlabel("H/R_s")
    a2.set_ylabel("W_c/R_s^(2/3)")
    a1.legend(fontsize=8)
    a2.legend(fontsize=8)
    _save(fig, outdir, "fig4")
    cols = ["split_radius", "fill_height", "x", "h_top", "h_top_err", "htop_over_Rs", "htop_err",
            "W_c", "W_c_err", "Wc_scaled", "axis_status", "m", "bands", "burn_in",
            "wall_fraction"]
    return claims, t[_present(t, cols)], dict(g, size_exponents=wc)


# --------------------------------------------------------------------------- Fig. 5
FIG5 = {"quick": dict(rss=(10, 15, 20), ratios=(0.5, 0.6, 0.7, 0.8, 0.9, 1.0), bands=200,
                      replicas=1),
        "full": dict(rss=(15, 35, 75, 90, 150, 300),
                     ratios=(0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85, 0.9, 0.95, 1.0, 1.1),
                     bands=None,
                     # the transition's width is 0.028 at R_s = 600 and 1200: points 0.01
                     # apart across it, and one on each plateau
                     extra=((600, (0.7, 0.71, 0.72, 0.725, 0.73, 0.74, 0.75, 0.76, 0.8)),
                            (1200, (0.71, 0.72, 0.73, 0.74, 0.75, 0.76))),
                     # independent replicas from this R_s on (their spread is the error):
                     # single runs there are shorter than their own slow relaxation needs
                     replicas=1, replicas_from=(300, 4))}
# the finite-size fit uses sizes from this R_s on as its alternative (size-range systematic)
FIG5_MIN_RS_ALT = 75
# bootstrap replicates of the per-size fits (each replicate refits every size)
FIG5_BOOT = {"quick": 100, "full": 200}


def fig5_build(form):
    g = FIG5[form]
    pts = [(rs, x) for rs in g["rss"] for x in g["ratios"]]
    pts += [(rs, x) for rs, xs in g.get("extra", ()) for x in xs]
    big, reps = g.get("replicas_from", (np.inf, g["replicas"]))
    return unique_points([Point(rounded_scene(rs, x, 0.0), g["bands"] or full_bands(rs),
                                observe=("omega",),
                                replicas=reps if rs >= big else g["replicas"])
                          for rs, x in pts])


def _mstep(x, xc, d):
    return 0.5 * (1 - special.erf((x - xc) / d))


_M_BOUNDS = (np.array([0.2, 1e-3]), np.array([2.0, 2.0]))   # (x_c, d): lower, upper


def _fit_m_many(x, M, e, p0, max_iter=500):
    """Weighted least-squares fits of :func:`_mstep` to every row of ``M`` at once.

    Levenberg-Marquardt on all rows together (a 2 x 2 solve per row and iteration, the
    Jacobian exact), each row started from ``p0`` and its steps kept inside ``_M_BOUNDS``; the
    weights are ``1 / max(e, 0.01)``. A row has converged when an accepted step moves both
    parameters by less than 1e-12 relative or lowers chi2 by less than 1e-13 of itself, or
    when no step, however short, lowers its chi2 (damping above 1e12: it sits on the minimum
    to rounding). It is the fit ``curve_fit`` does
    (chi2 no higher than curve_fit's; tests/integration/test_validation.py), for the
    bootstrap's hundreds of data sets at the cost of one.

    Returns
    -------
    P : ndarray, shape (rows, 2)
        ``(x_c, d)`` of each row.
    ok : ndarray of bool
        Whether the row converged; a row that did not (or went non-finite) is a failed fit.
    """
    lo, hi = _M_BOUNDS
    x = np.asarray(x, float)
    M = np.atleast_2d(np.asarray(M, float))
    w = 1.0 / np.maximum(np.asarray(e, float), 0.01)
    P = np.tile(np.clip(np.asarray(p0, float), lo, hi), (M.shape[0], 1))

    def residual(P):
        u = (x - P[:, :1]) / P[:, 1:]
        return (M - 0.5 * (1.0 - special.erf(u))) * w, u

    r, u = residual(P)
    chi2 = (r * r).sum(1)
    lam = np.full(M.shape[0], 1.0)
    ok = np.zeros(M.shape[0], bool)
    for _ in range(max_iter):
        todo = ~ok & np.isfinite(chi2)
        if not todo.any():
            break
        # dr/d(x_c) and dr/d(d): r = (m - f) w, f = (1 - erf(u))/2, u = (x - x_c)/d
        g = -w * np.exp(-u * u) / (np.sqrt(np.pi) * P[:, 1:])
        J0, J1 = g, g * u
        a, b, c = (J0 * J0).sum(1), (J0 * J1).sum(1), (J1 * J1).sum(1)
        g0, g1 = (J0 * r).sum(1), (J1 * r).sum(1)
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            a1, c1 = a * (1 + lam), c * (1 + lam)
            det = a1 * c1 - b * b
            step = np.column_stack([(-g0 * c1 + g1 * b) / det, (-g1 * a1 + g0 * b) / det])
        new = np.where(todo[:, None], np.clip(P + np.nan_to_num(step), lo, hi), P)
        r_new, u_new = residual(new)
        chi2_new = (r_new * r_new).sum(1)
        better = todo & (chi2_new < chi2)
        settled = ((np.abs(new - P).max(1) <= 1e-12 * (1 + np.abs(P).max(1)))
                   | (chi2 - chi2_new <= 1e-13 * chi2))
        P = np.where(better[:, None], new, P)
        r = np.where(better[:, None], r_new, r)
        u = np.where(better[:, None], u_new, u)
        chi2 = np.where(better, chi2_new, chi2)
        lam = np.where(better, lam / 10, np.where(todo, lam * 10, lam))
        ok |= todo & ((better & settled) | (~better & (lam > 1e12)))
    return P, ok & np.isfinite(P).all(1)


def _fit_m(x, m, e, p0=(0.75, 0.1)):
    P, ok = _fit_m_many(x, m, e, p0)
    if not ok[0]:
        raise RuntimeError("the fit of m(H/R_s) did not converge")
    return P[0]


def _m_quality(x, m, e, fit) -> FitQuality:
    """The per-size erf fit's test: chi^2 with the fit's own weights ``1 / max(e, 0.01)``."""
    return fit_quality(np.asarray(m, float) - _mstep(np.asarray(x, float), *fit),
                       np.maximum(np.asarray(e, float), 0.01), 2)


def _x_inf(rsv, xc, nu_inv):
    A = np.column_stack([np.ones_like(rsv), rsv ** -nu_inv])
    coef = np.linalg.lstsq(A, xc, rcond=None)[0]
    return float(coef[0]), A @ coef


#: The floor on m's error where m is compared (the per-size fit's weights use the same).
M_ERR_FLOOR = 0.01


def m_rises(table) -> pd.DataFrame:
    """Each step of m between neighbouring H/R_s at one size, in combined errors.

    ``z = (m[i+1] - m[i]) / sqrt(e_i^2 + e_{i+1}^2)`` with each error floored at
    ``M_ERR_FLOOR``: positive where m rises with the filling, which the physics forbids
    (a deeper layer closes the zone more often, never less).
    """
    rows = []
    for rs, sub in table.groupby("split_radius"):
        sub = sub.sort_values("x")
        x, m = sub["x"].to_numpy(float), sub["m"].to_numpy(float)
        e = np.maximum(sub["m_err"].fillna(0).to_numpy(float), M_ERR_FLOOR)
        for i in range(len(x) - 1):
            rows.append(dict(split_radius=int(rs), x_from=x[i], x_to=x[i + 1],
                             rise=float(m[i + 1] - m[i]),
                             z=float((m[i + 1] - m[i]) / np.hypot(e[i], e[i + 1]))))
    return pd.DataFrame(rows, columns=["split_radius", "x_from", "x_to", "rise", "z"])


def _monotone_claim(rises) -> Claim:
    worst = rises.loc[rises["z"].idxmax()] if len(rises) else None
    z = float(worst["z"]) if worst is not None else float("nan")
    verdict = "not tested" if worst is None else ("reproduced" if z <= K_SIGMA
                                                  else "contradicted")
    per = ", ".join(f"R_s={int(rs)}: {g['z'].max():+.1f}" for rs, g in
                    rises.groupby("split_radius"))
    detail = ("" if worst is None else
              ("contradicted: m rises beyond its errors, which the physics forbids: the errors "
               "understate the scatter there (single runs shorter than their relaxation need); "
               if z > K_SIGMA else "") +
              f"largest rise: R_s = {int(worst['split_radius'])}, H/R_s {worst['x_from']:.4g} -> "
              f"{worst['x_to']:.4g}, m {worst['rise']:+.3f} = {z:+.1f} combined errors (floor "
              f"{M_ERR_FLOOR:g}); largest step up per size: {per}")
    return Claim("Fig. 5: m(H/R_s) falls at every size (no rise beyond the errors)",
                 "falls", z, float("nan"),
                 f"no step up beyond {K_SIGMA:g} combined errors", verdict, detail=detail,
                 difference=z, significance=z)


#: The shift exponents the free finite-size fit tries.
FREE_EXPONENTS = np.arange(100, 3001) / 1000.0


def _x_inf_free(rsv, xc, grid=FREE_EXPONENTS):
    """The finite-size fit with its shift exponent free: the exponent on ``grid`` whose fit
    (:func:`_x_inf`, the same least squares) leaves the smallest residual. Returns
    ``(x_inf, exponent)``."""
    best = None
    for k in grid:
        x, pred = _x_inf(rsv, xc, float(k))
        r = float(np.sum((xc - pred) ** 2))
        if best is None or r < best[0]:
            best = (r, x, float(k))
    return best[1], best[2]


def _fss_subsets(rsv, xc, err, nu_inv) -> list[dict]:
    """The finite-size fit over every subset of at least 3 sizes (one degree of freedom)."""
    n = len(rsv)
    k0 = 3
    out = []
    for k in range(k0, n + 1):
        for idx in itertools.combinations(range(n), k):
            idx = list(idx)
            x, pred = _x_inf(rsv[idx], xc[idx], nu_inv)
            q = fit_quality(xc[idx] - pred, err[idx], 2)
            out.append(dict(sizes=[int(r) for r in rsv[idx]], n_sizes=k, x_inf=x,
                            chi2_dof=q.chi2_dof, p=q.p, rejected=bool(q.rejected)))
    return out


def _fss_decision(cands, stat, syst, tot, F) -> dict:
    """Which candidate limits the data exclude, and what a decision would take.

    A candidate is excluded when x_inf lies more than ``K_SIGMA`` total errors from it.
    With two or more left, separating the closest two needs a total error of at most
    their distance / (2 K_SIGMA) (a measurement at one of them then excludes the other
    with room for its own scatter); the statistical error shrinks as 1/sqrt(bands), the
    systematics (exponent, size subsets) do not.
    """
    left = [c for c in cands if not c["excluded"]]
    # the same decision without the size-subset systematic: a spread of subsets grows with a
    # disagreement between sizes and could absorb it, so the page shows both
    narrow = total_error(stat, {k: v for k, v in syst.items() if k != "size subsets"})
    left_narrow = [c["name"] for c in cands
                   if abs(c["difference"]) <= K_SIGMA * narrow]
    out = dict(left=[c["name"] for c in left], decided=None, needed_total=None,
               systematic_total=total_error(0.0, syst), bands_factor=None,
               total_without_subsets=narrow, left_without_subsets=left_narrow)
    also = (f"; without the size-subset systematic (total {narrow:.4f}) "
            + (f"{len(left_narrow)} left: {', '.join(left_narrow)}" if left_narrow
               else "none left"))
    largest = int(F["split_radius"].max())
    if len(left) == 1:
        out["decided"] = left[0]["name"]
        out["text"] = (f"decided at {K_SIGMA:g} total errors: x_c(inf) = {left[0]['x']:.4f} "
                       f"({left[0]['name']}); every other candidate excluded" + also)
        return out
    if not left:
        out["text"] = (f"every candidate excluded at {K_SIGMA:g} total errors: x_c(inf) lies at "
                       "none of them" + also)
        return out
    pairs = [(abs(a["x"] - b["x"]), a, b) for i, a in enumerate(left) for b in left[i + 1:]]
    sep, a, b = min(pairs, key=lambda t: t[0])
    need = sep / (2 * K_SIGMA)
    S = out["systematic_total"]
    out["needed_total"] = need
    txt = (f"not decided at {K_SIGMA:g} total errors: {len(left)} candidates left "
           f"({', '.join(c['name'] for c in left)}); telling {a['name']} ({a['x']:.4f}) from "
           f"{b['name']} ({b['x']:.4f}) needs a total error of at most {need:.4f} (now "
           f"{tot:.4f}: stat {stat:.4f}, systematics {S:.4f})")
    if S >= need:
        txt += (": the systematics alone exceed it, so longer runs cannot decide; they shrink "
                f"only with sizes beyond R_s = {largest} (the extrapolation's lever and the "
                "exponent), each size's x_c to the error the larger sizes have now")
    else:
        f = (stat / np.sqrt(need ** 2 - S ** 2)) ** 2
        out["bands_factor"] = float(f)
        txt += (f": at the present sizes, about {f:.1f} times the bands at every point "
                "(the statistical error falling as 1/sqrt(bands), the systematics fixed)")
    out["text"] = txt + also
    return out


def _decision_claim(xinf, tot, cands, decision) -> Claim:
    d = decision["decided"]
    verdict = "unresolved" if d is None and decision["left"] else (
        "reproduced" if d == "paper" else "contradicted")
    detail = decision["text"] + "; " + ", ".join(
        f"{c['name']} {c['x']:.4f}: {c['significance']:.1f} total errors"
        + (" (excluded)" if c["excluded"] else "") for c in cands)
    return Claim("Fig. 5: x_c(inf) at 0.735 (paper), not at the continuum switch, the continuum "
                 "open family's end or the stencil-8 lattice's alpha = 1 switch",
                 0.735, float(xinf), float(tot),
                 f"each candidate excluded beyond {K_SIGMA:g} total errors; decided when one "
                 "is left", verdict, detail=detail, total_err=float(tot))


def fig5_analyse(form, table, arrays, outdir):
    g = FIG5[form]
    n_boot = FIG5_BOOT[form]
    t = table.drop_duplicates(["split_radius", "fill_height"]).copy()
    t["x"] = t["fill_height"] / t["split_radius"]
    sizes = sorted(t["split_radius"].unique())
    data = {}
    for rs in sizes:
        sub = t[t["split_radius"] == rs].sort_values("x")
        data[rs] = (sub["x"].to_numpy(), sub["m"].to_numpy(), sub["m_err"].fillna(0).to_numpy())
    fits = {}
    for rs, (x, m, e) in data.items():
        try:
            fits[rs] = _fit_m(x, m, e)
        except (RuntimeError, ValueError):
            pass
    sizes = [rs for rs in sizes if rs in fits]
    # parametric bootstrap: replicate b redraws m at every size; a replicate in which any
    # size's fit fails is dropped as a whole and counted (no wrap-around, no silent loss)
    # (the draws are made replicate by replicate, size by size; all sizes are fitted at once)
    rng = np.random.default_rng(5)
    draws = [[np.clip(data[rs][1] + rng.normal(0, np.maximum(data[rs][2], 0.01)), 0, 1)
              for rs in sizes] for _ in range(n_boot)]
    B = np.empty((n_boot, len(sizes), 2))
    good = np.ones(n_boot, bool)
    for i, rs in enumerate(sizes):
        x, m, e = data[rs]
        B[:, i], ok = _fit_m_many(x, [d[i] for d in draws], e, fits[rs])
        good &= ok
    failed = int((~good).sum())
    B = B[good]                    # (replicates, sizes, 2)
    rises = m_rises(t)
    claims = [_monotone_claim(rises)]
    claims.append(not_tested("Fig. 5: the lattice model shows hysteresis", "hysteresis",
                             "every point starts from a fresh field at its own H; hysteresis "
                             "needs runs that carry the field from one H to the next, which "
                             "the model as implemented does not do"))
    if "burn_in" in t and len(t):
        per = (t.assign(frac=t["burn_in"] / t["bands"]).groupby("split_radius")["frac"].max())
        claims.append(no_criterion(
            "Fig. 5: the steady state is reached fast", "fast", float(per.max()),
            "ours: the largest fraction of a point's bands that its burn-in rule discarded; "
            "per R_s: " + ", ".join(f"{int(r)}: {v:.2f}" for r, v in per.items()) + " (the "
            "transition's slow relaxation, tau_open, sets it at the largest sizes)"))
    # each size's errors: the bootstrap's spread, scaled by sqrt(chi2/dof) where the size's
    # own chi^2 rejects its erf (p < 0.05); the unscaled spread is kept beside them
    mq = {rs: _m_quality(*data[rs], fits[rs]) for rs in sizes}
    F = pd.DataFrame([dict(split_radius=rs, x_c=fits[rs][0], width=fits[rs][1],
                           x_c_err=float(B[:, i, 0].std()) * mq[rs].scale if len(B) else np.nan,
                           width_err=float(B[:, i, 1].std()) * mq[rs].scale if len(B)
                           else np.nan,
                           x_c_err_unscaled=float(B[:, i, 0].std()) if len(B) else np.nan,
                           chi2=mq[rs].chi2, **_quality_cols(mq[rs]))
                      for i, rs in enumerate(sizes)])
    boot_note = f"{len(B)} bootstrap replicates, {failed} with a failed fit dropped"
    params = dict(g, fits=F.to_dict("records"), bootstrap=dict(replicates=len(B), failed=failed),
                  monotone=dict(largest_z=float(rises["z"].max()) if len(rises) else None,
                                steps_up_beyond=int((rises["z"] > K_SIGMA).sum()),
                                steps=int(len(rises))))
    if len(F) >= 3 and len(B):
        rsv = F["split_radius"].to_numpy(float)
        lr = np.log(rsv)
        slope, icpt = (float(v) for v in np.polyfit(lr, np.log(F["width"]), 1))
        sl_b = np.array([np.polyfit(lr, np.log(b[:, 1]), 1)[0] for b in B])
        # the width law's test: the line against each size's (scaled) log-width error
        wq = fit_quality(np.log(F["width"]) - (icpt + slope * lr),
                         F["width_err"] / F["width"], 2)
        slope_err = float(sl_b.std())
        big = rsv >= FIG5_MIN_RS_ALT
        slope_big = float(np.polyfit(lr[big], np.log(F["width"][big]), 1)[0]) if big.sum() >= 2 \
            else float("nan")
        claims.append(grade("Fig. 5: transition width ~ R_s^(-1/2)", slope, slope_err, -0.5,
                            {f"size range (R_s >= {FIG5_MIN_RS_ALT})": abs(slope_big - slope)},
                            detail=boot_note, fit=wq))
        slope_err_scaled = slope_err * wq.scale
        # finite-size scaling: x_c(R) = x_inf + a R^(-1/nu), 1/nu = -slope (the width law)
        nu_inv = max(-slope, 0.1)
        xc = F["x_c"].to_numpy()
        xinf, pred = _x_inf(rsv, xc, nu_inv)
        # the fit's test against each size's x_c error (scaled where that size's fit is
        # rejected; with the bootstrap's unscaled spreads it is stricter, and given beside)
        fq = fit_quality(xc - pred, np.maximum(F["x_c_err"].to_numpy(), 1e-4), 2)
        fq_raw = fit_quality(xc - pred, np.maximum(F["x_c_err_unscaled"].to_numpy(), 1e-4), 2)
        fss_chi2 = fq.chi2_dof
        xb = np.array([_x_inf(rsv, b[:, 0], nu_inv)[0] for b in B])
        xinf_err = float(xb.std())
        lo = _x_inf(rsv, xc, max(nu_inv - K_SIGMA * slope_err_scaled, 0.1))[0]
        hi = _x_inf(rsv, xc, nu_inv + K_SIGMA * slope_err_scaled)[0]
        s_width = max(abs(lo - xinf), abs(hi - xinf)) / K_SIGMA
        # the shift exponent need not be the width's (corrections to scaling): the fit with
        # it free, and the larger of the two differences is the exponent's systematic
        x_free, k_free = _x_inf_free(rsv, xc)
        s_exp = max(s_width, abs(x_free - xinf))
        x_one = _x_inf(rsv, xc, 1.0)[0]
        # the largest three sizes alone, without a scaling form: their weighted mean
        top = np.argsort(rsv)[-3:]
        wt = 1 / np.maximum(F["x_c_err"].to_numpy()[top], 1e-4) ** 2
        x_top = float(np.sum(wt * xc[top]) / wt.sum())
        x_top_err = float(1 / np.sqrt(wt.sum()))
        top_q = fit_quality(xc[top] - x_top, np.maximum(F["x_c_err"].to_numpy()[top], 1e-4), 1)
        # every subset of at least 3 sizes, fitted with the same exponent: the spread of the
        # subsets whose own fit is accepted is the size-range systematic
        subs = _fss_subsets(rsv, xc, np.maximum(F["x_c_err"].to_numpy(), 1e-4), nu_inv)
        ok_x = np.array([d["x_inf"] for d in subs if not d["rejected"]])
        s_sub = float(ok_x.std()) if len(ok_x) >= 2 else float("nan")
        syst = {"shift exponent": s_exp, "size subsets": s_sub}
        tr = continuum_table.transition()
        lat, lat_rs = continuum_table.lattice_switch(8)
        # (names without "=" or ",": the page picks them as candidates[name=...])
        cand = (("paper", 0.735), ("continuum switch", tr.switch),
                ("continuum open end", tr.open_vanishes),
                ("stencil-8 lattice switch", lat))
        c = grade("Fig. 5: transition point (H/R_s)_c from finite-size scaling", xinf, xinf_err,
                  0.735, syst, detail="", fit=fq, alternatives=dict(cand[1:]))
        tot = c.total_err
        sub_txt = (f"{len(subs)} size subsets of >= {subs[0]['n_sizes'] if subs else 0} sizes, "
                   f"{len(ok_x)} with an accepted fit: x_inf {ok_x.min():.4f} to "
                   f"{ok_x.max():.4f} (systematic: their std)" if len(ok_x) else
                   f"{len(subs)} size subsets, none with an accepted fit")
        c.detail += (f"; x_c(R_s) = x_inf + a R_s^(-{nu_inv:.2f}), chi2/dof = {fss_chi2:.2f} "
                     f"(with the unscaled per-size errors {fq_raw.chi2_dof:.2f}, p = "
                     f"{fq_raw.p:.2g}); "
                     f"exponent 1/nu +- {K_SIGMA:g} sigma gives {min(lo, hi):.4f} to "
                     f"{max(lo, hi):.4f} (half-range / {K_SIGMA:g} = {s_width:.4f}); the "
                     f"exponent free gives {x_free:.4f} (1/nu = {k_free:.3f}); systematic: the "
                     f"larger, {s_exp:.4f}; exponent 1 gives {x_one:.4f}; {sub_txt}; the "
                     f"largest three sizes' weighted mean {x_top:.4f} +- {x_top_err:.4f} "
                     f"({top_q.text()}); per size: " +
                     ", ".join(f"R_s={int(r)}: {a:.3f}+-{b:.3f}" + (" (scaled)" if sc else "")
                               for r, a, b, sc in zip(F["split_radius"], F["x_c"], F["x_c_err"],
                                                      F["scaled"])) + "; " + boot_note)
        claims.append(c)
        # the paper: x_c lies close to the upper limit of the continuum's hysteresis window
        upper = grade("Fig. 5: x_c lies close to the upper hysteresis limit (the "
                      "continuum's open family ends)", xinf, xinf_err, tr.open_vanishes,
                      syst, fit=fq, paper_label=f"{tr.open_vanishes:.4f}",
                      alternatives={"paper's x_c": 0.735, "continuum switch": tr.switch})
        claims.append(upper)
        # alpha = 1 as the lattice version of the Unger model: its own switch per stencil
        lb = read_table(continuum_table.LATTICE_BIAS)
        for st in (8, 16):
            sw = lb[(lb["quantity"] == "switch") & (lb["stencil"] == st)].sort_values("R_s")
            if len(sw) >= 2:
                a, b = sw.iloc[-2], sw.iloc[-1]
                claims.append(grade(
                    f"Fig. 5: alpha = 1 is a lattice version of the Unger model: its switch "
                    f"(stencil {st}, R_s = {int(b['R_s'])}) at the continuum's",
                    float(b["lattice"]), 0.5 / float(b["R_s"]) / np.sqrt(3), tr.switch,
                    {f"finite size (R_s {int(a['R_s'])} -> {int(b['R_s'])})":
                     abs(float(b["lattice"]) - float(a["lattice"]))},
                    paper_label=f"{tr.switch:.4f}",
                    detail="ours: the midpoint between the last open and the first closed "
                    "integer H, over R_s (docs/continuum.md); stat: that half-step as a "
                    "uniform error"))
        # the candidate limits, each in total errors of x_inf, and what would decide them
        cands = [dict(name=n, x=v, difference=xinf - v, significance=abs(xinf - v) / tot,
                      excluded=bool(abs(xinf - v) > K_SIGMA * tot)) for n, v in cand]
        decision = _fss_decision(cands, xinf_err * fq.scale, syst, tot, F)
        # what the next size would show: the form's x_c at twice the largest R_s (fixed and
        # free exponent) against the largest sizes' plateau, and the x_c error that tells them
        # apart at K_SIGMA (each way)
        r_next = 2.0 * float(rsv.max())
        a_fix = float(np.linalg.lstsq(np.column_stack([np.ones_like(rsv), rsv ** -nu_inv]),
                                      xc, rcond=None)[0][1])
        a_free = float(np.linalg.lstsq(np.column_stack([np.ones_like(rsv), rsv ** -k_free]),
                                       xc, rcond=None)[0][1])
        nxt = dict(split_radius=int(r_next), form=xinf + a_fix * r_next ** -nu_inv,
                   form_free=x_free + a_free * r_next ** -k_free, plateau=x_top)
        nxt["x_c_err_needed"] = abs(nxt["form_free"] - x_top) / (2 * K_SIGMA)
        decision["next_size"] = nxt
        # the plateau of the largest sizes is a reading without a scaling form: where its own
        # fit is accepted and it leaves other candidates than the form, the data do not decide
        plateau_left = [n for n, v in cand if abs(x_top - v) <= K_SIGMA * x_top_err]
        decision["plateau_left"] = plateau_left
        conflict = (not top_q.rejected) and set(plateau_left) != set(decision["left"])
        if conflict and decision["decided"] is not None:
            decision["text"] = ("not decided by the data; the scaling form alone: "
                                + decision["text"])
            decision["decided"] = None
        decision["text"] += (
            f"; the largest three sizes agree on x_c = {x_top:.4f} +- {x_top_err:.4f} "
            f"({top_q.text()}), " + ", ".join(
                f"{c['name']} {abs(x_top - c['x']) / x_top_err:.1f}" for c in
                [dict(name=n, x=v) for n, v in cand[:3]]) + " errors away: were x_c(R_s) "
            "settled there, the candidates left would be "
            + (", ".join(plateau_left) if plateau_left else "none") + f". At R_s = "
            f"{int(r_next)} the form predicts {nxt['form']:.4f} (exponent free: "
            f"{nxt['form_free']:.4f}) against the plateau's {x_top:.4f}: one size more, with "
            f"its x_c to +-{nxt['x_c_err_needed']:.4f}, would tell them apart")
        if conflict and upper.verdict != "unresolved":
            upper.verdict = "unresolved"
            upper.detail = (f"unresolved: the largest three sizes' plateau ({x_top:.4f} +- "
                            f"{x_top_err:.4f}, its own fit accepted) and the scaling form "
                            "leave different candidates: the form decides the claim, not the "
                            "data; " + upper.detail)
        if conflict and c.verdict == "reproduced":
            c.verdict = "unresolved"
            c.detail = (f"unresolved: the largest three sizes' plateau ({x_top:.4f} +- "
                        f"{x_top_err:.4f}, its own fit accepted) leaves "
                        f"{', '.join(plateau_left) or 'no candidate'}, the scaling form "
                        f"{', '.join(decision['left']) or 'no candidate'}: the form decides "
                        "the claim, not the data; one size more decides it (the open "
                        "question's row); " + c.detail)
        claims.append(_decision_claim(xinf, tot, cands, decision))
        params.update(width_law=dict(slope=slope, slope_err=slope_err_scaled,
                                     slope_err_unscaled=slope_err, **_quality_cols(wq)))
        params.update(fss=dict(nu_inv=nu_inv, x_inf=xinf, x_inf_err=xinf_err * fq.scale,
                               x_inf_err_unscaled=xinf_err, chi2_dof=fss_chi2, dof=fq.dof,
                               p=fq.p, scaled=fq.rejected, chi2_dof_unscaled_inputs=fq_raw.chi2_dof,
                               p_unscaled_inputs=fq_raw.p,
                               exponent_range=[lo, hi], exponent_one=x_one,
                               exponent_width_systematic=s_width, x_inf_free=x_free,
                               exponent_free=k_free, exponent_systematic=s_exp,
                               largest_three=dict(sizes=[int(r) for r in rsv[top]],
                                                  x_c_mean=x_top, x_c_mean_err=x_top_err,
                                                  **_quality_cols(top_q),
                                                  candidates=[dict(name=n, x=v, significance=abs(
                                                      x_top - v) / x_top_err)
                                                      for n, v in cand]),
                               subsets=subs, subsets_accepted=int(len(ok_x)),
                               subsets_systematic=s_sub, subsets_min_sizes=(
                                   subs[0]["n_sizes"] if subs else None),
                               subsets_range=[float(ok_x.min()), float(ok_x.max())]
                               if len(ok_x) else None,
                               lattice_switch_rs=lat_rs, total_err=tot, candidates=cands,
                               decision=decision))
    fig, (a1, a3, a2) = plt.subplots(1, 3, figsize=(15, 4.4))
    xs = np.linspace(0.4, 1.2, 400)
    # one colour per size for its points and its curve, from a sequential palette by R_s
    cmap = plt.get_cmap("viridis")
    order = sorted(data)
    colour = {rs: cmap(0.85 * i / max(len(order) - 1, 1)) for i, rs in enumerate(order)}
    t_tr = continuum_table.transition()
    zoom = (0.68, 0.82)
    big4 = order[-4:]
    for ax, sizes_here in ((a1, order), (a3, big4)):
        for rs in sizes_here:
            x, m, e = data[rs]
            ax.errorbar(x, m, e, fmt="o", ms=4, capsize=2, color=colour[rs], label=f"R_s={rs}")
            if rs in fits:
                ax.plot(xs, _mstep(xs, *fits[rs]), "-", lw=1, color=colour[rs])
        for v, ls in ((t_tr.switch, "-"), (t_tr.closed_appears, ":"), (t_tr.open_vanishes, ":")):
            ax.axvline(v, color="k", ls=ls, lw=0.8)
        ax.set_xlabel("H/R_s")
        ax.set_ylabel("m = omega(0, H)/Omega")
        ax.legend(fontsize=8)
    a3.set_xlim(*zoom)
    a3.set_title(f"the transition, R_s >= {big4[0] if big4 else 0} (lines: continuum switch, "
                 "hysteresis window)", fontsize=8)
    if len(F):
        rsv = F["split_radius"].to_numpy(float)
        a2.errorbar(rsv, F["width"], F["width_err"], fmt="o", label="transition width")
        a2.plot(rsv, F["width"].iloc[0] * (rsv / rsv[0]) ** -0.5, "k--", label="slope -1/2")
        a2.set_xscale("log")
        a2.set_yscale("log")
        a2.set_xlabel("R_s")
        a2.set_ylabel("width of m(H/R_s)")
        a2.legend(fontsize=8)
    _save(fig, outdir, "fig5")
    cols = ["split_radius", "fill_height", "x", "m", "m_err", "tau_open", "bands", "burn_in",
            "wall_fraction", "replicas", "bands_per_run", "m_within_err", "m_spread",
            "error_too_short", "too_short_runs", "wall_s"]
    return claims, t[_present(t, cols)], params


# --------------------------------------------------------------------------- refresh `path`
# quick: the creep is fastest early (the slope is against ln(band)); 3000 bands resolve it at
# 6 sigma with the quick seeds, 6000 bands at 2.5
PATHREF = {"quick": dict(rs=12, H=8, bands=3000), "full": dict(rs=30, H=20, bands=40000)}
# the mean strength is written (and judged) as means over blocks of this many bands
PATH_BLOCK = 20


def path_build(form):
    g = PATHREF[form]
    s = Scene(split_radius=g["rs"], fill_height=g["H"], disorder=0.5)
    return [Point(s, g["bands"], ("costs",)), Point(s.replace(refresh="path"), g["bands"], ("costs",))]


def _creep(y, start):
    """Slope of ``y`` against ln(t) from ``start`` on, and its error (residuals' tau_int)."""
    from shearzone_graph.stats import log_drift_z

    t = np.arange(1, len(y) + 1, dtype=float)
    A = np.column_stack([np.ones(len(y) - start), np.log(t[start:])])
    coef = np.linalg.lstsq(A, y[start:], rcond=None)[0]
    z, tau = log_drift_z(y, start)
    return float(coef[1]), float(abs(coef[1] / z)) if z else float("nan"), tau


def path_analyse(form, table, arrays, outdir):
    g = PATHREF[form]
    if "mean_xi" in table:   # from the runs: block means of the mean strength per band
        n = min(len(v) for v in table["mean_xi"]) // PATH_BLOCK * PATH_BLOCK
        series = pd.DataFrame({"band": np.arange(n // PATH_BLOCK) * PATH_BLOCK + PATH_BLOCK / 2})
        for rule, v in zip(table["refresh"], table["mean_xi"]):
            series[f"mean_xi_{rule}"] = np.asarray(v[:n], float).reshape(-1, PATH_BLOCK).mean(1)
    else:                    # from the committed CSV
        series = table
    if "mean_xi_nn" not in series:   # an older table without the creep series
        why = "the committed table holds no mean-strength series; rerun the entry"
        return ([not_tested("Refresh 'nn': the mean strength reaches a steady state (no creep)",
                            "slope 0", why),
                 not_tested("Refresh 'path': the mean strength creeps up (no steady state)",
                            "> 0", why)], series, g)
    claims = []
    fig, ax = plt.subplots(figsize=(6, 4))
    for rule in ("nn", "path"):
        y = series[f"mean_xi_{rule}"].to_numpy()
        start = len(y) // 10
        s, se, tau = _creep(y, start)
        ax.plot(series["band"], y, lw=0.8, label=f"refresh {rule}")
        detail = (f"slope of the mean strength against ln(band) over bands "
                  f"{int(series['band'].iloc[start])}-{int(series['band'].iloc[-1])} (means over "
                  f"{PATH_BLOCK} bands); residual tau_int {tau:.0f} blocks")
        if rule == "path":
            claims.append(grade_exceeds("Refresh 'path': the mean strength creeps up (no steady "
                                        "state)", s, se, 0.0, detail=detail))
        else:
            claims.append(grade("Refresh 'nn': the mean strength reaches a steady state (no creep)",
                                s, se, 0.0, detail=detail))
    ax.set_xscale("log")
    ax.set_xlabel("band")
    ax.set_ylabel("mean strength variable xi")
    ax.legend(fontsize=8)
    _save(fig, outdir, "claim_path_refresh")
    return claims, series, g


# --------------------------------------------------------------------------- variants
VARIANTS = {"quick": dict(rs=20, bands=200, replicas=1, ratios=(0.5,)),
            "full": dict(rs=90, bands=1500, replicas=4, ratios=(0.5, 0.25))}
VARIANT_GRID = [dict(paths=p, cost_rule=c, stencil=s) for p in ("free", "directed")
                for c in ("midpoint", "arrival") for s in (8, 16)]
PAPER_VARIANT = "free/midpoint/8"     # the package's default
LITERAL_VARIANT = "directed/arrival/8"   # the paper's text read literally (docs/model.md)


def variants_build(form):
    g = VARIANTS[form]
    pts = []
    for v in VARIANT_GRID:
        # one R_s, nothing grouped across sizes: the rounded H (and its exact H/R_s) will do
        pts += [Point(rounded_scene(g["rs"], x, 0.5, **v), g["bands"], replicas=g["replicas"])
                for x in g["ratios"]]
    return pts


def variants_analyse(form, table, arrays, outdir):
    g = VARIANTS[form]
    t = table.copy()
    if "variant" not in t:
        t["x"] = t["fill_height"] / t["split_radius"]
        t["Rc_over_Rs"] = t["R_c"] / t["split_radius"]
        t["Rc_err"] = t["R_c_err"] / t["split_radius"]
        t["variant"] = t["paths"] + "/" + t["cost_rule"] + "/" + t["stencil"].astype(str)
    t["empirical"] = empirical_rc(t["x"])
    t["dev"] = t["Rc_over_Rs"] - t["empirical"]

    def scores(dev):
        return {v: float(np.sqrt(np.mean(dev[idx] ** 2)))
                for v, idx in t.groupby("variant").groups.items()}
    score = scores(t["dev"].to_numpy())
    # resamples: each R_c/R_s drawn within its error (the replicas' spread in the full form)
    rng = np.random.default_rng(7)
    wins = dict.fromkeys(score, 0)
    err = t["Rc_err"].fillna(0.0).to_numpy()
    draws = {v: [] for v in score}
    for _ in range(N_BOOT):
        s = scores(t["dev"].to_numpy() + rng.normal(0, 1, len(t)) * err)
        wins[min(s, key=s.get)] += 1
        for v in s:
            draws[v].append(s[v])
    draws = {v: np.array(d) for v, d in draws.items()}
    conf = {v: w / N_BOOT for v, w in wins.items()}
    spread = {v: float(d.std()) for v, d in draws.items()}
    p = conf[PAPER_VARIANT]
    ranked = sorted(score, key=score.get)
    listing = "; ".join(f"{v}: {score[v]:.4f} +- {spread[v]:.4f} (best in {conf[v]:.2f})"
                        for v in ranked)
    claims = [Claim("Variant study: the default variant (free paths, midpoint rule, stencil 8) "
                    "reproduces 1 - R_c/R_s = (H/R_s)^2.5 at alpha = 0.5 best", PAPER_VARIANT, p,
                    float("nan"), f"best in at least {CONFIDENCE:.3f} of resamples",
                    best_of(conf, PAPER_VARIANT)[0], variant=ranked[0],
                    detail="; ".join(t for t in (best_of(conf, PAPER_VARIANT)[1], "ours: "
                    "fraction of resamples (R_c/R_s within its error) in which it is "
                    "best; RMS deviation of R_c/R_s from the law at H/R_s = 0.25, 0.5 (+- its "
                    "spread over resamples): " + listing) if t))]
    # the paper's text read literally: nearest and next-nearest neighbours (stencil 8),
    # S = sum u_i dl_i (the arrival rule) and "the directed path" (directed paths)
    if LITERAL_VARIANT in score:
        d = draws[LITERAL_VARIANT] - draws[PAPER_VARIANT]
        claims.append(grade(f"Variant study: the paper's text read literally ({LITERAL_VARIANT}: "
                            "'directed path', S = sum u_i dl_i, nearest and next-nearest "
                            "neighbours) fits the law as well as the default: RMS(literal) - "
                            f"RMS({PAPER_VARIANT})", score[LITERAL_VARIANT] - score[PAPER_VARIANT],
                            float(d.std()), 0.0, variant=LITERAL_VARIANT,
                            detail="error: spread of the difference over the resamples"))
    fig, ax = plt.subplots(figsize=(8, 4))
    for x, sub in t.groupby("x"):
        ax.errorbar(sub["variant"], sub["Rc_over_Rs"], sub["Rc_err"], fmt="o", label=f"H/R_s={x:g}")
        ax.axhline(float(empirical_rc(x)), ls="--", lw=0.8)
    ax.set_ylabel("R_c/R_s (alpha = 0.5)")
    ax.tick_params(axis="x", rotation=45)
    ax.legend(fontsize=8)
    _save(fig, outdir, "variants")
    cols = ["variant", "x", "Rc_over_Rs", "Rc_err", "empirical", "dev", "W", "W_err", "bands"]
    return claims, t[cols], dict(g, scores=score, score_spread=spread, best_confidence=conf)


entry("fig1", "Fig. 1: log occurrence maps",
      "log P(r, h) for R_s = 150: open (H = 100) and closed (H = 150) zones.")((fig1_build, fig1_analyse))
entry("fig2", "Fig. 2: surface position R_c/R_s vs H/R_s",
      "R_s = 90, alpha = 0, 0.43, 0.5, 0.6; solid: Unger continuum; dashed: 1 - (H/R_s)^2.5; "
      "inset log-log.")((fig2_build, fig2_analyse))
entry("fig3", "Fig. 3: surface width W/R_s^(2/3) vs H/R_s",
      "alpha = 0.43 for R_s = 90..600 (lower), alpha = 0 for R_s = 150, 300 (upper); "
      "solid: (H/R_s)^(2/3).")((fig3_build, fig3_analyse))
entry("fig4", "Fig. 4: closed zones, h_top/R_s and W_c/R_s^(2/3)",
      "alpha = 0.43, R_s = 90..600; solid: Unger continuum.")((fig4_build, fig4_analyse))
entry("fig5", "Fig. 5: order parameter m vs H/R_s at alpha = 0",
      "R_s = 15..600; inset: transition width vs R_s, dashed slope 0.5.")((fig5_build, fig5_analyse))
entry("claim_path_refresh", "Claim: refresh 'path' reaches no steady state",
      "Paper: if only the path were refreshed, no steady state; the mean strength creeps up.")(
    (path_build, path_analyse))
entry("variants", "Variant study", "Headline numbers under every path variant, cost rule and "
      "stencil.")((variants_build, variants_analyse))
