"""The paper's figures and claims, one entry each (see common.py for the machinery).

Each entry states its grid for the ``quick`` form (CI) and the ``full`` form
(the paper's sizes, as far as this machine allows), and the tolerance of each
comparison next to the claim.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy.optimize import curve_fit
from scipy.special import erf

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from shearzone_graph import Scene, unger_curves, unger_transition  # noqa: E402

from .common import Claim, Point, entry, within  # noqa: E402

DEFAULT = dict(stencil=8, paths="free", cost_rule="midpoint", refresh="nn")


def full_bands(rs):
    """Bands for the full form: the transient (MSER burn-in) grew to ~1400 bands at R_s = 300
    in 3000-band runs, so the run length grows with the lattice: 20 R_s, within [3000, 12000]."""
    return int(max(3000, min(12000, 20 * rs)))


def scene(rs, ratio, alpha, **kw):
    d = dict(DEFAULT)
    d.update(kw)
    return Scene(split_radius=int(rs), fill_height=max(1, int(round(ratio * rs))),
                 disorder=float(alpha), **d)


def _save(fig, outdir, name):
    from matplotlib.ticker import NullFormatter

    for ax in fig.axes:   # log axes: label decades only, not every minor tick
        for axis, scale in ((ax.xaxis, ax.get_xscale()), (ax.yaxis, ax.get_yscale())):
            if scale == "log":
                axis.set_minor_formatter(NullFormatter())
    outdir.mkdir(parents=True, exist_ok=True)
    fig.savefig(outdir / f"{name}.png", dpi=120, bbox_inches="tight")
    plt.close(fig)


def _nan(x):
    return float(x) if x is not None and np.isfinite(x) else float("nan")


# --------------------------------------------------------------------------- Fig. 1
FIG1 = {"quick": dict(rs=30, H=(20, 30), alpha=0.43, bands=1500),
        "full": dict(rs=150, H=(100, 150), alpha=0.43, bands=3000)}


def fig1_build(form):
    g = FIG1[form]
    return [Point(Scene(split_radius=g["rs"], fill_height=H, disorder=g["alpha"]), g["bands"])
            for H in g["H"]]


def fig1_analyse(form, table, arrays, outdir):
    g = FIG1[form]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    claims = []
    for ax, (_, row), arr, kind in zip(axes, table.iterrows(), arrays, ["open", "closed"]):
        P = arr["occurrence"]
        with np.errstate(divide="ignore"):
            im = ax.imshow(np.log10(P.T), origin="lower", cmap="gray_r", aspect="equal",
                           vmin=-4, vmax=0)
        ax.set_title(f"R_s={g['rs']}, H={row['fill_height']} ({kind}); m={row['m']:.3f}")
        ax.set_xlabel("r")
        ax.set_ylabel("h")
        want = 1.0 if kind == "open" else 0.0
        claims.append(Claim(f"Fig. 1: H={row['fill_height']} gives a{'n' if kind == 'open' else ''} "
                            f"{kind} zone (m = {want:.0f})", want, row["m"], row["m_err"],
                            "|m - paper| <= 0.1",
                            "reproduced" if abs(row["m"] - want) <= 0.1 else "not reproduced"))
    fig.colorbar(im, ax=axes, label="log10 P(r, h)")
    _save(fig, outdir, "fig1")
    return claims, table[["split_radius", "fill_height", "disorder", "m", "m_err", "bands",
                          "burn_in"]], g


# --------------------------------------------------------------------------- Fig. 2
FIG2 = {"quick": dict(rs=30, ratios=(0.2, 0.4, 0.6), alphas=(0.0, 0.43, 0.5, 0.6), bands=1500),
        "full": dict(rs=90, ratios=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7),
                     alphas=(0.0, 0.43, 0.5, 0.6), bands=6000)}


def fig2_build(form):
    g = FIG2[form]
    return [Point(scene(g["rs"], x, a), g["bands"]) for a in g["alphas"] for x in g["ratios"]]


def empirical_rc(x):
    return 1.0 - np.asarray(x) ** 2.5


def fig2_analyse(form, table, arrays, outdir):
    g = FIG2[form]
    rs = g["rs"]
    t = table.copy()
    t["x"] = t["fill_height"] / rs
    t["Rc_over_Rs"] = t["R_c"] / rs
    t["Rc_err"] = t["R_c_err"] / rs
    xs = np.linspace(0.02, 0.74, 80)
    cont = unger_curves(xs)
    fig, (ax, ins) = plt.subplots(1, 2, figsize=(11, 4.2))
    ax.plot(cont["H_over_Rs"], cont["Rc_over_Rs"], "k-", label="continuum (alpha = 1)")
    ax.plot(xs, empirical_rc(xs), "k--", label="1 - (H/R_s)^2.5")
    chi = {}
    for a, sub in t.groupby("disorder"):
        ax.errorbar(sub["x"], sub["Rc_over_Rs"], sub["Rc_err"], fmt="o", ms=4, capsize=2,
                    label=f"alpha = {a:g}")
        # The empirical law is a fit to experiments over H/R_s <~ 0.6 with its own
        # scatter; our error bars (~1e-3) are far smaller, so shapes are compared
        # by the RMS deviation over that range, not by a chi2 in our errors.
        ok = (sub["surface_status"] == "ok") & (sub["x"] <= 0.6 + 1e-9)
        res = (sub["Rc_over_Rs"] - empirical_rc(sub["x"]))[ok]
        chi[a] = float(np.sqrt(np.mean(res ** 2))) if ok.sum() else float("nan")
        y = 1 - sub["Rc_over_Rs"]
        ins.errorbar(sub["x"], y, sub["Rc_err"], fmt="o", ms=4, capsize=2, label=f"alpha = {a:g}")
    ins.plot(cont["H_over_Rs"], 1 - cont["Rc_over_Rs"], "k-")
    ins.plot(xs, xs ** 2.5, "k--")
    ins.set_xscale("log")
    ins.set_yscale("log")
    ins.set_xlabel("H/R_s")
    ins.set_ylabel("1 - R_c/R_s")
    ax.set_xlabel("H/R_s")
    ax.set_ylabel("R_c/R_s")
    ax.set_title(f"surface position, R_s = {rs}")
    ax.legend(fontsize=8)
    _save(fig, outdir, "fig2")
    graded = {k: v for k, v in chi.items() if np.isfinite(v)}
    best = min(graded, key=graded.get) if graded else float("nan")
    claims = [Claim("Fig. 2: the alpha that best matches 1 - R_c/R_s = (H/R_s)^2.5", 0.5, best,
                    float("nan"), "best of {0, 0.43, 0.5, 0.6} by RMS deviation: 0.5 reproduced; 0.43 or 0.6 partly",
                    "reproduced" if best == 0.5 else ("partly reproduced" if best in (0.43, 0.6)
                                                      else "not reproduced"),
                    detail="RMS deviation of R_c/R_s from the empirical law, H/R_s <= 0.6: " + ", ".join(
                        f"alpha={k:g}: {v:.4f}" for k, v in chi.items()))]
    # more disorder lowers R_c: mean difference alpha=0.6 minus alpha=0 over common H
    a0 = t[t["disorder"] == 0.0].set_index("x")
    a6 = t[t["disorder"] == 0.6].set_index("x")
    common = a0.index.intersection(a6.index)
    d = (a6.loc[common, "Rc_over_Rs"] - a0.loc[common, "Rc_over_Rs"])
    de = np.sqrt(a6.loc[common, "Rc_err"] ** 2 + a0.loc[common, "Rc_err"] ** 2)
    dm, dme = float(d.mean()), float(np.sqrt((de ** 2).sum()) / len(d))
    claims.append(Claim("Fig. 2: more disorder lowers R_c (R_c(0.6) - R_c(0) averaged over H, /R_s)",
                        "> 0", dm, dme, "reproduced if > 2 sigma above 0",
                        "reproduced" if dm > 2 * dme else ("partly reproduced" if dm > 0
                                                            else "not reproduced")))
    # log-log slope at the smallest H/R_s against 2.5 (the paper: deviates slightly)
    sub = t[t["disorder"] == 0.5].sort_values("x")
    if len(sub) >= 2:
        y = 1 - sub["Rc_over_Rs"].to_numpy()
        x = sub["x"].to_numpy()
        ok = y > 0
        if ok.sum() >= 2:
            sl = np.diff(np.log(y[ok]))[0] / np.diff(np.log(x[ok]))[0]
            claims.append(Claim("Fig. 2 inset: log-log slope of 1 - R_c/R_s at the two smallest "
                                "H/R_s, alpha = 0.5 (paper: deviates slightly from 2.5)", 2.5,
                                float(sl), float("nan"), "reproduced if below 2.4 (towards the "
                                "continuum's small-H exponent 2)",
                                "reproduced" if sl < 2.4 else "not reproduced",
                                detail="continuum small-H law: 1 - R_c/R_s = x^2/2 + x^4/4"))
    cols = ["disorder", "split_radius", "fill_height", "x", "Rc_over_Rs", "Rc_err", "W", "W_err",
            "surface_status", "m", "bands", "burn_in", "tau_end_r"]
    return claims, t[cols], dict(g, rms_deviation=chi)


# --------------------------------------------------------------------------- Fig. 3
FIG3 = {"quick": dict(sets=((0.43, (20, 40)), (0.0, (40,))), ratios=(0.2, 0.35, 0.5), bands=1500),
        "full": dict(sets=((0.43, (90, 150, 300, 600)), (0.0, (150, 300))),
                     ratios=(0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7), bands=None)}


def fig3_build(form):
    g = FIG3[form]
    return [Point(scene(rs, x, a), g["bands"] or full_bands(rs)) for a, rss in g["sets"]
            for rs in rss for x in g["ratios"]]


def fig3_analyse(form, table, arrays, outdir):
    g = FIG3[form]
    t = table.copy()
    t["x"] = t["fill_height"] / t["split_radius"]
    t["W_scaled"] = t["W"] / t["split_radius"] ** (2 / 3)
    t["W_scaled_err"] = t["W_err"] / t["split_radius"] ** (2 / 3)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    xs = np.linspace(0.05, 0.75, 50)
    ax.plot(xs, xs ** (2 / 3), "k-", label="(H/R_s)^(2/3)")
    claims = []
    expo = []
    for (a, rs), sub in t.groupby(["disorder", "split_radius"]):
        ax.errorbar(sub["x"], sub["W_scaled"], sub["W_scaled_err"], fmt="o-", ms=4, capsize=2,
                    label=f"alpha={a:g}, R_s={rs}")
        ok = (sub["surface_status"] == "ok") & (sub["x"] <= 0.5) & np.isfinite(sub["W"])
        if ok.sum() >= 3:
            lx, ly = np.log(sub["fill_height"][ok]), np.log(sub["W"][ok])
            w = 1 / np.maximum(sub["W_err"][ok] / sub["W"][ok], 1e-3) ** 2
            p, cov = np.polyfit(lx, ly, 1, w=np.sqrt(w), cov="unscaled")
            expo.append((a, rs, p[0], float(np.sqrt(cov[0, 0]))))
    ax.set_xlabel("H/R_s")
    ax.set_ylabel("W / R_s^(2/3)")
    ax.set_yscale("log")
    ax.set_xscale("log")
    ax.legend(fontsize=7)
    _save(fig, outdir, "fig3")
    for a, rs, e, ee in expo:
        claims.append(Claim(f"Fig. 3: W ~ H^beta, beta close to 2/3 (alpha={a:g}, R_s={rs}, "
                            "H/R_s <= 0.5)", 2 / 3, e, ee, "reproduced if |beta - 2/3| <= 2 err + 0.05",
                            within(e, ee, 2 / 3, 0.05)))
    # collapse: spread of W/R_s^(2/3) among R_s at alpha = 0.43
    sub = t[(t["disorder"] == 0.43) & (t["surface_status"] == "ok") & (t["x"] <= 0.5)]
    chis = []
    for x, grp in sub.groupby("x"):
        if len(grp) >= 2:
            v, e = grp["W_scaled"].to_numpy(), np.maximum(grp["W_scaled_err"].to_numpy(), 1e-6)
            mu = np.sum(v / e ** 2) / np.sum(1 / e ** 2)
            chis.append(float(np.sum(((v - mu) / e) ** 2) / (len(v) - 1)))
    if chis:
        c = float(np.mean(chis))
        claims.append(Claim("Fig. 3: W/R_s^(2/3) collapses over R_s at alpha = 0.43 (H/R_s <= 0.5)",
                            "collapse", c, float("nan"), "collapse quality chi2/dof <= 3 reproduced, "
                            "<= 10 partly", "reproduced" if c <= 3 else
                            ("partly reproduced" if c <= 10 else "not reproduced"),
                            detail="chi2/dof of W/R_s^(2/3) about its weighted mean at each H/R_s"))
    # alpha = 0 wider than alpha = 0.43 at the same R_s
    rs_common = set(t[t["disorder"] == 0.0]["split_radius"]) & set(t[t["disorder"] == 0.43]["split_radius"])
    for rs in sorted(rs_common):
        a0 = t[(t["disorder"] == 0.0) & (t["split_radius"] == rs)].set_index("x")["W"]
        a4 = t[(t["disorder"] == 0.43) & (t["split_radius"] == rs)].set_index("x")["W"]
        r = float(np.nanmean(a0 / a4))
        claims.append(Claim(f"Fig. 3: smaller alpha gives wider zones (W(0)/W(0.43), R_s={rs})", "> 1",
                            r, float("nan"), "reproduced if > 1", "reproduced" if r > 1 else
                            "not reproduced"))
    cols = ["disorder", "split_radius", "fill_height", "x", "W", "W_err", "W_scaled", "W_scaled_err",
            "surface_status", "R_c", "bands", "burn_in", "tau_end_r"]
    return claims, t[cols], dict(g, exponents=expo)


# --------------------------------------------------------------------------- Fig. 4
FIG4 = {"quick": dict(rss=(20, 40), ratios=(1.0, 1.5), alpha=0.43, bands=1500),
        "full": dict(rss=(90, 150, 300), ratios=(0.8, 1.0, 1.25, 1.5, 2.0), alpha=0.43, bands=None,
                     extra=((600, (1.0, 1.5)),))}


def fig4_build(form):
    g = FIG4[form]
    pts = [(rs, x) for rs in g["rss"] for x in g["ratios"]]
    pts += [(rs, x) for rs, xs in g.get("extra", ()) for x in xs]
    return [Point(scene(rs, x, g["alpha"]), g["bands"] or full_bands(rs)) for rs, x in pts]


def fig4_analyse(form, table, arrays, outdir):
    g = FIG4[form]
    t = table.copy()
    t["x"] = t["fill_height"] / t["split_radius"]
    t["htop_over_Rs"] = t["h_top"] / t["split_radius"]
    t["htop_err"] = t["h_top_err"] / t["split_radius"]
    t["Wc_scaled"] = t["W_c"] / t["split_radius"] ** (2 / 3)
    t["Wc_scaled_err"] = t["W_c_err"] / t["split_radius"] ** (2 / 3)
    xs = np.linspace(0.75, 2.2, 40)
    cont = unger_curves(xs)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    a1.plot(cont["H_over_Rs"], cont["htop_over_Rs"], "k-", label="continuum")
    claims = []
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
    big = t[t["split_radius"] == max(g["rss"])]
    cmap = dict(zip(np.round(cont["H_over_Rs"], 6), cont["htop_over_Rs"]))
    for _, row in big.iterrows():
        c = float(unger_curves([row["x"]])["htop_over_Rs"].iloc[0])
        claims.append(Claim(f"Fig. 4: h_top/R_s follows the continuum at H/R_s={row['x']:.2f} "
                            f"(R_s={row['split_radius']})", c, _nan(row["htop_over_Rs"]),
                            _nan(row["htop_err"]), "reproduced if within 2 err + 0.03",
                            within(_nan(row["htop_over_Rs"]), _nan(row["htop_err"]), c, 0.03),
                            detail=f"axis fit status {row['axis_status']}"))
    # W_c ~ R_s^(2/3): exponent of W_c vs R_s at each H/R_s
    for x, sub in t.groupby("x"):
        ok = (sub["axis_status"] == "ok") & np.isfinite(sub["W_c"])
        if ok.sum() >= 2:
            lx, ly = np.log(sub["split_radius"][ok]), np.log(sub["W_c"][ok])
            if ok.sum() > 2:
                p, cov = np.polyfit(lx, ly, 1, cov=True)
                err = float(np.sqrt(cov[0, 0]))
            else:   # two sizes: the slope, its error from the two W_c errors
                p = np.polyfit(lx, ly, 1)
                rel = (sub["W_c_err"][ok] / sub["W_c"][ok]).to_numpy()
                err = float(np.sqrt(np.sum(rel ** 2)) / abs(np.diff(lx.to_numpy())[0]))
            claims.append(Claim(f"Fig. 4: W_c ~ R_s^(2/3) at H/R_s={x:.2f}", 2 / 3, float(p[0]), err,
                                "reproduced if within 2 err + 0.1", within(float(p[0]), err, 2 / 3, 0.1)))
    del cmap
    cols = ["split_radius", "fill_height", "x", "htop_over_Rs", "htop_err", "W_c", "W_c_err",
            "Wc_scaled", "axis_status", "m", "bands", "burn_in"]
    return claims, t[cols], g


# --------------------------------------------------------------------------- Fig. 5
FIG5 = {"quick": dict(rss=(15, 30), ratios=(0.5, 0.6, 0.7, 0.8, 0.9, 1.0, 1.1), bands=1500),
        "full": dict(rss=(15, 35, 75, 150, 300), ratios=(0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.85,
                                                    0.9, 0.95, 1.0, 1.1), bands=None,
                     extra=((600, (0.6, 0.65, 0.7, 0.725, 0.75, 0.8, 0.85)),))}


def fig5_build(form):
    g = FIG5[form]
    pts = [(rs, x) for rs in g["rss"] for x in g["ratios"]]
    pts += [(rs, x) for rs, xs in g.get("extra", ()) for x in xs]
    return [Point(scene(rs, x, 0.0), g["bands"] or full_bands(rs), observe=("omega",))
            for rs, x in pts]


def _mstep(x, xc, d):
    return 0.5 * (1 - erf((x - xc) / d))


def _fit_m(x, m, e):
    e = np.maximum(e, 0.01)
    p, cov = curve_fit(_mstep, x, m, p0=(0.75, 0.1), sigma=e, bounds=([0.2, 1e-3], [2.0, 2.0]))
    return p, np.sqrt(np.diag(cov))


def fig5_analyse(form, table, arrays, outdir, n_boot=200):
    g = FIG5[form]
    t = table.copy()
    t["x"] = t["fill_height"] / t["split_radius"]
    rng = np.random.default_rng(5)
    fits = []
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    xs = np.linspace(0.4, 1.2, 200)
    for rs, sub in t.groupby("split_radius"):
        sub = sub.sort_values("x")
        x, m, e = sub["x"].to_numpy(), sub["m"].to_numpy(), sub["m_err"].fillna(0).to_numpy()
        a1.errorbar(x, m, e, fmt="o", ms=4, capsize=2, label=f"R_s={rs}")
        try:
            p, pe = _fit_m(x, m, e)
        except (RuntimeError, ValueError):
            continue
        boots = []
        for _ in range(n_boot):
            mb = np.clip(m + rng.normal(0, np.maximum(e, 0.01)), 0, 1)
            try:
                boots.append(_fit_m(x, mb, e)[0])
            except (RuntimeError, ValueError):
                pass
        boots = np.array(boots)
        fits.append(dict(split_radius=rs, x_c=p[0], width=p[1], x_c_err=boots[:, 0].std(),
                         width_err=boots[:, 1].std(), boots=boots))
        a1.plot(xs, _mstep(xs, *p), "-", lw=1)
    t_tr = unger_transition()
    for v, ls in ((t_tr.switch, "-"), (t_tr.closed_appears, ":"), (t_tr.open_vanishes, ":")):
        a1.axvline(v, color="k", ls=ls, lw=0.8)
    a1.set_xlabel("H/R_s")
    a1.set_ylabel("m = omega(0, H)/Omega")
    a1.legend(fontsize=8)
    claims = []
    F = pd.DataFrame([{k: v for k, v in f.items() if k != "boots"} for f in fits])
    if len(F) >= 2:
        rsv = F["split_radius"].to_numpy(float)
        # width exponent: bootstrap the log-log slope
        sl = []
        for b in range(n_boot):
            wb = np.array([f["boots"][b % len(f["boots"]), 1] for f in fits])
            sl.append(np.polyfit(np.log(rsv), np.log(wb), 1)[0])
        slope = float(np.polyfit(np.log(rsv), np.log(F["width"]), 1)[0])
        slope_err = float(np.std(sl))
        a2.errorbar(rsv, F["width"], F["width_err"], fmt="o", label="transition width")
        a2.plot(rsv, F["width"].iloc[0] * (rsv / rsv[0]) ** -0.5, "k--", label="slope -1/2")
        a2.set_xscale("log")
        a2.set_yscale("log")
        a2.set_xlabel("R_s")
        a2.set_ylabel("width of m(H/R_s)")
        a2.legend(fontsize=8)
        claims.append(Claim("Fig. 5: transition width ~ R_s^(-1/2)", -0.5, slope, slope_err,
                            "reproduced if within 2 err + 0.1", within(slope, slope_err, -0.5, 0.1)))
        # finite-size scaling: x_c(R) = x_inf + a R^(-1/nu) with 1/nu = -slope (the width law);
        # bootstrap over the per-size fits.
        nu_inv = max(-slope, 0.1)
        def xinf_of(xc):
            A = np.column_stack([np.ones_like(rsv), rsv ** -nu_inv])
            return np.linalg.lstsq(A, xc, rcond=None)[0][0]
        xinf = float(xinf_of(F["x_c"].to_numpy()))
        A = np.column_stack([np.ones_like(rsv), rsv ** -nu_inv])
        coef = np.linalg.lstsq(A, F["x_c"].to_numpy(), rcond=None)[0]
        resid = (F["x_c"].to_numpy() - A @ coef) / np.maximum(F["x_c_err"].to_numpy(), 1e-4)
        fss_chi2 = float(np.sum(resid ** 2) / max(len(rsv) - 2, 1))
        xb = [xinf_of(np.array([f["boots"][b % len(f["boots"]), 0] for f in fits]))
              for b in range(n_boot)]
        xinf_err = float(np.std(xb))
        claims.append(Claim("Fig. 5: transition point (H/R_s)_c from finite-size scaling", 0.735,
                            xinf, xinf_err, "reproduced if within 2 err + 0.02",
                            within(xinf, xinf_err, 0.735, 0.02),
                            detail=f"x_c(R_s) = x_inf + a R_s^(-{nu_inv:.2f}), quality chi2/dof = "
                            f"{fss_chi2:.2f} (bootstrap errors of x_c); per size: " + ", ".join(
                                f"R_s={int(r)}: {xc:.3f}+-{xe:.3f}" for r, xc, xe in
                                zip(F["split_radius"], F["x_c"], F["x_c_err"])) +
                            f"; continuum switch {t_tr.switch:.4f}, open vanishes {t_tr.open_vanishes:.4f}"))
    _save(fig, outdir, "fig5")
    cols = ["split_radius", "fill_height", "x", "m", "m_err", "tau_open", "bands", "burn_in"]
    return claims, t[cols], dict(g, fits=F.to_dict("records") if len(F) else [])


# --------------------------------------------------------------------------- refresh `path`
# Power of the drift test, measured (R_s = 20, H = 13, 15000 bands, 5 seeds): nn stationary 5/5
# (z <= 3.1), path flagged 4/5 (z = 2.4, 10.0, 12.9, 15.1, 16.2).
PATHREF = {"quick": dict(rs=20, H=13, bands=15000), "full": dict(rs=30, H=20, bands=40000)}


def path_build(form):
    g = PATHREF[form]
    s = Scene(split_radius=g["rs"], fill_height=g["H"], disorder=0.5)
    return [Point(s, g["bands"], ("costs",)), Point(s.replace(refresh="path"), g["bands"], ("costs",))]


def path_analyse(form, table, arrays, outdir):
    g = PATHREF[form]
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.bar(["nn", "path"], table["stationary"].astype(int))
    ax.set_ylabel("reported stationary (1) / not (0)")
    _save(fig, outdir, "claim_path_refresh")
    nn_ok = bool(table["stationary"].iloc[0])
    path_bad = not bool(table["stationary"].iloc[1])
    claims = [Claim("Refresh 'path' reaches no steady state; 'nn' does", "path: no; nn: yes",
                    float(path_bad and nn_ok), float("nan"),
                    "reproduced if nn is reported stationary and path is not",
                    "reproduced" if (nn_ok and path_bad) else "not reproduced",
                    detail="; ".join(f"{r}: {n}" for r, n in zip(["nn", "path"], table["notes"])))]
    return claims, table[["refresh", "stationary", "burn_in", "bands", "notes"]], g


# --------------------------------------------------------------------------- variants
VARIANTS = {"quick": dict(rs=30, bands=1500), "full": dict(rs=90, bands=3000)}
VARIANT_GRID = [dict(paths=p, cost_rule=c, stencil=s) for p in ("free", "directed")
                for c in ("midpoint", "arrival") for s in (8, 16)]


def variants_build(form):
    g = VARIANTS[form]
    pts = []
    for v in VARIANT_GRID:
        pts.append(Point(scene(g["rs"], 0.5, 0.5, **v), g["bands"]))
        pts.append(Point(scene(g["rs"], 0.25, 0.5, **v), g["bands"]))
    return pts


def variants_analyse(form, table, arrays, outdir):
    g = VARIANTS[form]
    t = table.copy()
    t["x"] = t["fill_height"] / t["split_radius"]
    t["Rc_over_Rs"] = t["R_c"] / t["split_radius"]
    t["Rc_err"] = t["R_c_err"] / t["split_radius"]
    t["empirical"] = empirical_rc(t["x"])
    t["dev"] = t["Rc_over_Rs"] - t["empirical"]
    t["variant"] = t["paths"] + "/" + t["cost_rule"] + "/" + t["stencil"].astype(str)
    score = t.groupby("variant")["dev"].apply(lambda d: float(np.sqrt(np.mean(d ** 2))))
    fig, ax = plt.subplots(figsize=(8, 4))
    for x, sub in t.groupby("x"):
        ax.errorbar(sub["variant"], sub["Rc_over_Rs"], sub["Rc_err"], fmt="o", label=f"H/R_s={x:g}")
        ax.axhline(float(empirical_rc(x)), ls="--", lw=0.8)
    ax.set_ylabel("R_c/R_s (alpha = 0.5)")
    ax.tick_params(axis="x", rotation=45)
    ax.legend(fontsize=8)
    _save(fig, outdir, "variants")
    best = score.idxmin()
    paper = "free/midpoint/8"
    # Two independent full runs of the paper's variant at R_s = 90 differed by 0.004 in R_c/R_s:
    # variants closer than that to the best score are not distinguished.
    tol = 0.004
    tied = sorted(k for k, v in score.items() if v - score.min() <= tol)
    claims = [Claim("Variant study: which variant reproduces 1 - R_c/R_s = (H/R_s)^2.5 at alpha = 0.5 best",
                    "free/midpoint/8 (the paper's)", float(score[paper]), float("nan"),
                    f"reproduced if the paper's variant is within {tol} (run-to-run spread) of the "
                    "best RMS deviation", "reproduced" if paper in tied else "not reproduced",
                    variant=best, detail="RMS deviation of R_c/R_s from the law at H/R_s = 0.25, "
                    "0.5: " + "; ".join(f"{k}: {v:.4f}" for k, v in score.sort_values().items())
                    + f"; indistinguishable from the best: {', '.join(tied)}")]
    cols = ["variant", "x", "Rc_over_Rs", "Rc_err", "empirical", "dev", "W", "W_err", "bands"]
    return claims, t[cols], dict(g, scores=score.to_dict())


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
