"""How well the erf describes the zone's profiles, on the surface and on the axis.

    python -m validation.profile_fit [--replicas 4] [--bands 6000]

The paper: "If the shear zones are far from the system boundaries the error function is a
very good fit for the angular velocity", and on the axis "this works as well as on the
surface provided the shear zone is not too close to the boundaries". This command runs
Fig. 3's surface scenes (alpha = 0.43, R_s = 90, H/R_s = 0.1 ... 0.5) and Fig. 4's closed
scenes at the same R_s (H/R_s = 1, 1.5, 2), and H = R_s at R_s = 15 ... 90 for the
half-Gaussian of the axis profile, as independent replicas, pools each scene's
profile over its replicas, fits the erf to the pooled profile and writes
``validation/profile_fit.csv``: per scene and profile (``bands``: those kept after the
burn-ins, over all replicas), the fit's chi2/dof and p, the
largest deviation of the erf from the measured profile (a fraction of Omega) with its
leave-one-replica-out jackknife error, and how far the zone lies from the boundaries in
units of its width; on the axis also the largest deviation of the closest half-Gaussian
``exp(-(h/w)^2)``. Fig. 3's and Fig. 4's analyses read the table (about a minute).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

TABLE = Path(__file__).with_name("profile_fit.csv")
#: the paper's "very good fit", read as: the erf stays within this fraction of Omega of the
#: measured profile everywhere (fixed before the table was first measured)
GOOD = 0.02
#: "far from the boundaries": the zone's centre lies more than this many widths from both ends
AWAY = 2.0
SURFACE = (90, (9, 18, 27, 36, 45))      # Fig. 3's R_s = 90 heights, H/R_s = 0.1 ... 0.5
AXIS = (90, (90, 135, 180))              # Fig. 4's closed scenes at R_s = 90, H/R_s = 1 ... 2
#: the half-Gaussian's scenes: H = R_s ("moderate H <= R_s") from small to large R_s
HALF = ((15, 15), (30, 30), (60, 60), (90, 90))
#: the paper's "works well only for small systems R_s <~ 30"
HALF_RS = 30
DISORDER = 0.43
SEED = 20061113


def _profiles(kind: str, rs: int, h: int, replicas: int, bands: int, seed: int):
    """The replicas' profiles ``(x, [y_1, ...], [bands used, ...])`` of one scene."""
    from shearzone_graph import Scene, simulate

    ys, used = [], []
    ss = np.random.SeedSequence([seed, rs, h])
    for child in ss.spawn(replicas):
        res = simulate(Scene(split_radius=rs, fill_height=h, disorder=DISORDER), bands=bands,
                       engine="auto", rng=child, progress=False, observe=("omega",))
        x, y = res.surface_profile() if kind == "surface" else res.axis_profile()
        ys.append(np.asarray(y, dtype=float))
        used.append(res.bands - res.burn_in)
    return np.asarray(x, dtype=float), ys, used


def deviation(x, y, kind: str):
    """The erf fit of ``y`` and its largest absolute deviation from ``y``."""
    from shearzone_graph.fits import erf_profile, fit_profile

    f = fit_profile(x, y, kind)
    if not np.isfinite(f.position):
        return f, float("nan")
    return f, float(np.max(np.abs(y - erf_profile(x, f.position, f.width))))


def half_gaussian(h, y):
    """The half-Gaussian ``exp(-(h/w)^2)`` closest to the axis profile ``y`` (least squares in
    ``w``) and its largest absolute deviation from ``y``."""
    from scipy.optimize import minimize_scalar

    def sse(w):
        return float(np.sum((y - np.exp(-(h / w) ** 2)) ** 2))
    w = float(minimize_scalar(sse, bounds=(0.1, 10.0 * max(h[-1], 1.0)), method="bounded").x)
    return w, float(np.max(np.abs(y - np.exp(-(h / w) ** 2))))


def _jackknife(values_loo) -> float:
    v = np.asarray(values_loo, dtype=float)
    n = len(v)
    return float(np.sqrt((n - 1) / n * np.sum((v - v.mean()) ** 2)))


def row(kind: str, rs: int, h: int, x, ys, used, bands: int | None = None) -> dict:
    """One scene's line of the table: the pooled fit and the jackknife over replicas."""
    from shearzone_graph.fits import profile_quality

    w = np.asarray(used, dtype=float)
    Y = np.asarray(ys)
    pooled = (w[:, None] * Y).sum(axis=0) / w.sum()
    f, dev = deviation(x, pooled, kind)
    n = len(Y)
    loo = [(np.delete(w, i)[:, None] * np.delete(Y, i, axis=0)).sum(axis=0) / np.delete(w, i).sum()
           for i in range(n)]
    dev_err = _jackknife([deviation(x, y, kind)[1] for y in loo])
    extra = {}
    if kind == "axis":
        hw, hdev = half_gaussian(x, pooled)
        extra = dict(half_gauss_width=hw, half_gauss_dev=hdev,
                     half_gauss_dev_err=_jackknife([half_gaussian(x, y)[1] for y in loo]))
    # per-point errors: the spread of the replicas' profiles (each replica independent)
    y_err = Y.std(axis=0, ddof=1) / np.sqrt(n)
    q = profile_quality(x, pooled, y_err, f, float(w.sum()))
    end = x[-1] if kind == "surface" else float(h)
    return dict(profile=kind, split_radius=rs, fill_height=h, x=h / rs, disorder=DISORDER,
                replicas=n, bands_per_replica=bands, bands=int(w.sum()), status=f.status, position=f.position,
                width=f.width, from_start=f.position / f.width,
                from_end=(end - f.position) / f.width, chi2=q.chi2, dof=q.dof,
                chi2_dof=q.chi2_dof, p=q.p, max_dev=dev, max_dev_err=dev_err, **extra)


def rows(replicas: int = 4, bands: int = 6000, seed: int = SEED, log=print) -> list[dict]:
    out = []
    scenes = ([("surface", SURFACE[0], h) for h in SURFACE[1]]
              + [("axis", AXIS[0], h) for h in AXIS[1]]
              + [("axis", rs, h) for rs, h in HALF if (rs, h) not in
                 {(AXIS[0], hh) for hh in AXIS[1]}])
    for kind, rs, h in scenes:
        x, ys, used = _profiles(kind, rs, h, replicas, bands, seed)
        out.append(row(kind, rs, h, x, ys, used, bands))
        r = out[-1]
        log(f"  {kind} R_s={rs} H={h}: max |y - erf| = {r['max_dev']:.4f} +- "
            f"{r['max_dev_err']:.4f}, chi2/dof {r['chi2_dof']:.2f} (p = {r['p']:.2g}), "
            f"{r['from_start']:.1f} / {r['from_end']:.1f} widths from the ends"
            + (f"; half-Gaussian {r['half_gauss_dev']:.4f}" if kind == "axis" else ""))
    return out


def read():
    """The committed table (a DataFrame), checked by ``validation.schema``."""
    from .schema import read_table

    return read_table(TABLE)


def away(t):
    """The rows whose zone lies more than :data:`AWAY` widths from both ends."""
    return t[(t["from_start"] > AWAY) & (t["from_end"] > AWAY) & t["max_dev"].notna()]


def main(argv=None) -> int:
    """``python -m validation.profile_fit ARGV``: its exit status (bad values or an
    unwritable output: one line and 2; an interrupt: one line and 130)."""
    import pandas as pd

    from shearzone_graph.cli.kit import InputError, Parser, guarded, int_at_least

    prog = "python -m validation.profile_fit"
    p = Parser(prog=prog, description=__doc__.split("\n\n")[0])
    p.add_argument("--replicas", type=int_at_least(2), default=4)
    p.add_argument("--bands", type=int_at_least(1), default=6000)
    p.add_argument("--out", default=str(TABLE), help="the table (default: the committed one)")

    def work() -> int:
        try:
            a = p.parse_args(argv)
        except SystemExit as exc:  # --help, or a usage error (one line, status 2)
            return int(exc.code or 0)
        out = Path(a.out)
        if not out.parent.is_dir():
            raise InputError(f"--out {a.out!r}: no such folder {str(out.parent)!r}")
        t = pd.DataFrame(rows(a.replicas, a.bands, log=lambda s: print(s, flush=True)))
        try:
            t.to_csv(out, index=False)
        except OSError as exc:
            raise InputError(f"--out {a.out!r}: cannot write it: {exc.strerror}") from None
        print(f"wrote {out} ({len(t)} rows)")
        return 0

    return guarded(prog, work)


if __name__ == "__main__":
    sys.exit(main())
