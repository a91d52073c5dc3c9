"""Do the error bars cover?  Scatter of independent runs against the errors the runs report.

    python -m validation.calibration [--form quick|full] [--out DIR]

For each scene, ``K`` independent runs give values ``x_k`` with reported errors
``e_k``; the *calibration ratio* of an estimator is

    ratio = std(x_k, ddof=1) / sqrt(mean(e_k^2)),

about 1 for an honest error, with its own uncertainty ``ratio / sqrt(2 (K - 1))``
(the relative error of a standard deviation from ``K`` values). Two estimators
are measured, on the same total number of bands per result:

``single``
    one run of ``bands`` bands; the error is the run's own block jackknife
    (``simulate``; blocks of consecutive bands after the burn-in, at least
    ``BLOCK_TAUS`` tau_int of the slowest series long). A run too short to hold
    ``MIN_BLOCKS`` such blocks says so (``error_too_short``); the table gives the
    ratio over all single runs and over the runs that are not flagged
    (estimator ``single_ok``), which must lie in ``ACCEPT``.
``replicas``
    ``REPLICAS`` independent runs of ``bands / REPLICAS`` bands each
    (``run_replicas``); the value is their mean and the error their spread,
    ``std / sqrt(REPLICAS)`` (``combine_replicas``).

Seeds: run ``k`` of scene ``s`` uses ``SeedSequence(ROOT_SEED, spawn_key=(w, 2, k))``
(single) or the children of ``SeedSequence(ROOT_SEED, spawn_key=(w, 3, k))``
(replicas), with ``w`` the scene's 64-bit word, so every number is reproducible
and no two runs share a stream.

Writes ``calibration_runs.csv`` (every result), ``calibration.csv`` (one row per
scene, estimator and observable) and ``calibration.json`` (parameters, version).
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

import shearzone_graph as szg
from shearzone_graph.engines import fastest_engine
from shearzone_graph import Scene, simulate
from shearzone_graph.dynamics import run_replicas
from shearzone_graph.sweep import scene_word

from .common import ROOT_SEED
from .schema import read_table

OBSERVABLES = ("R_c", "W", "h_top", "W_c", "m")
REPLICAS = 4
#: Fewer unflagged single runs than this leave the scene's ``single_ok`` row ungraded:
#: its runs are flagged as too short to bound their own error.
MIN_GRADED = 8
# A calibrated estimator has a ratio within this band (the acceptance range).
ACCEPT = (0.75, 1.33)


@dataclass(frozen=True)
class CalScene:
    """One scene of the study: lattice, run length, number of independent results."""

    label: str
    split_radius: int
    fill_height: int
    disorder: float
    bands: int
    runs: int
    replica_runs: int
    observables: tuple

    def scene(self) -> Scene:
        return Scene(split_radius=self.split_radius, fill_height=self.fill_height,
                     disorder=self.disorder)


_OPEN = ("R_c", "W")
_CLOSED = ("h_top", "W_c")
SCENES = {
    # CI: tiny lattices, short runs; enough results to bound the ratio to ~+-0.2.
    "quick": (
        CalScene("open, tiny", 12, 6, 0.5, 240, 12, 12, _OPEN),
        CalScene("closed, tiny", 10, 10, 0.43, 240, 12, 12, _CLOSED),
    ),
    # CI, single runs: tiny lattices long enough that most runs bound their own error.
    "bounded": (
        CalScene("open, tiny", 12, 6, 0.5, 800, 16, 0, _OPEN),
        CalScene("closed, tiny", 10, 10, 0.43, 1600, 12, 0, _CLOSED),
    ),
    # The table in docs/accuracy.md: R_s = 30-300, short (bands < 20 R_s) and long runs,
    # alpha = 0 and 0.5 (0.43 for closed zones), open and closed zones. The ratio's own
    # error, 1/sqrt(2K), must resolve the 0.75-1.33 band: the long scenes, where most single
    # runs flag themselves too short, have 160-192 single runs so that 40 or more are not
    # flagged (``single_ok``).
    "full": (
        CalScene("open, long", 30, 15, 0.5, 1600, 192, 48, _OPEN),
        CalScene("open, short", 60, 30, 0.5, 800, 48, 48, _OPEN),
        CalScene("open, long", 90, 45, 0.5, 3200, 160, 32, _OPEN),
        CalScene("open, short", 150, 75, 0.5, 800, 32, 32, _OPEN),
        CalScene("open, short", 300, 150, 0.5, 1200, 24, 24, _OPEN),
        CalScene("open, alpha 0, short", 60, 30, 0.0, 800, 48, 48, _OPEN),
        CalScene("closed, long", 30, 30, 0.43, 1600, 192, 48, _CLOSED),
        CalScene("closed, short", 90, 90, 0.43, 800, 32, 32, _CLOSED),
        CalScene("transition, alpha 0", 30, 23, 0.0, 1600, 48, 48, _OPEN + _CLOSED + ("m",)),
    ),
}
ESTIMATORS = ("single", "replicas")


def _seed(sc: Scene, stream: int, k: int) -> np.random.SeedSequence:
    return np.random.SeedSequence(ROOT_SEED, spawn_key=(scene_word(sc), stream, k))


def run_scene(cs: CalScene, estimators=ESTIMATORS, log=print, have=frozenset()) -> pd.DataFrame:
    """Every result of one scene: ``runs`` single runs and ``replica_runs`` replica groups.

    ``have``: ``(estimator, k)`` already computed (``study(extend=True)``), not run again.
    """
    sc = cs.scene()
    engine = fastest_engine(sc)
    rows = []
    t0 = time.perf_counter()
    for k in range(cs.runs if "single" in estimators else 0):
        if ("single", k) in have:
            continue
        res = simulate(sc, bands=cs.bands, engine=engine, rng=_seed(sc, 2, k), observe=("omega",),
                       progress=False)
        s = res.summary()
        rows.append(dict(estimator="single", k=k, **{o: s[o] for o in OBSERVABLES},
                         **{f"{o}_err": s[f"{o}_err"] for o in OBSERVABLES},
                         burn_in=res.burn_in, block_len=res.block_len,
                         too_short=bool(res.error_too_short), tau_slow=res.error_tau))
    for k in range(cs.replica_runs if "replicas" in estimators else 0):
        if ("replicas", k) in have:
            continue
        comb, reps = run_replicas(sc, bands=cs.bands // REPLICAS, replicas=REPLICAS, engine=engine,
                                  rng=_seed(sc, 3, k), observe=("omega",))
        rows.append(dict(estimator="replicas", k=k, **{o: comb[o] for o in OBSERVABLES},
                         **{f"{o}_err": comb[f"{o}_err"] for o in OBSERVABLES},
                         burn_in=int(np.mean([r.burn_in for r in reps])),
                         block_len=int(np.mean([r.block_len for r in reps]))))
    d = pd.DataFrame(rows, columns=None if rows else ["estimator", "k"])
    for f, v in (("label", cs.label), ("split_radius", cs.split_radius),
                 ("fill_height", cs.fill_height), ("disorder", cs.disorder), ("bands", cs.bands),
                 ("engine", engine)):
        d.insert(0, f, v)
    log(f"  R_s={cs.split_radius} H={cs.fill_height} alpha={cs.disorder} {cs.bands} bands, "
        f"{'+'.join(estimators)}: {time.perf_counter() - t0:.0f} s")
    return d


def ratio(values, errors) -> tuple[float, float, int]:
    """Calibration ratio ``std(values) / rms(errors)``, its uncertainty, and the count used.

    Results with a non-finite value or error are left out (and counted out).

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> r, e, n = ratio(rng.normal(0, 2, 400), np.full(400, 2.0))
    >>> abs(r - 1) < 3 * e, n
    (True, 400)
    """
    v = np.asarray(values, dtype=float)
    e = np.asarray(errors, dtype=float)
    ok = np.isfinite(v) & np.isfinite(e)
    v, e = v[ok], e[ok]
    n = len(v)
    if n < 3 or not np.any(e > 0):
        return float("nan"), float("nan"), n
    r = float(np.std(v, ddof=1) / math.sqrt(np.mean(e ** 2)))
    return r, r / math.sqrt(2 * (n - 1)), n


def table(runs: pd.DataFrame, scenes) -> pd.DataFrame:
    """One row per scene, estimator and observable: the ratio and its uncertainty."""
    out = []
    for cs in scenes:
        sub = runs[(runs["split_radius"] == cs.split_radius) & (runs["fill_height"] == cs.fill_height)
                   & (runs["disorder"] == cs.disorder) & (runs["bands"] == cs.bands)]
        groups = [(est, sub[sub["estimator"] == est]) for est in ESTIMATORS]
        if "too_short" in sub:
            single = groups[0][1]
            groups.insert(1, ("single_ok", single[~single["too_short"].fillna(False).astype(bool)]))
        groups = [(est, g) for est, g in groups if len(g) or est == "single_ok"]
        for est, g in groups:
            flagged = int(g["too_short"].fillna(False).astype(bool).sum()) if "too_short" in g else 0
            for o in cs.observables:
                r, re, n = ratio(g[o], g[f"{o}_err"])
                out.append(dict(label=cs.label, split_radius=cs.split_radius,
                                fill_height=cs.fill_height, disorder=cs.disorder, bands=cs.bands,
                                estimator=est, observable=o, runs=n, ratio=r, ratio_err=re,
                                scatter=(float(np.nanstd(g[o], ddof=1))
                                         if g[o].notna().sum() > 1 else float("nan")),
                                rms_error=(float(np.sqrt(np.nanmean(g[f"{o}_err"] ** 2)))
                                           if len(g) else float("nan")),
                                flagged=flagged, within=bool(ACCEPT[0] <= r <= ACCEPT[1])))
    return pd.DataFrame(out)


def markdown(tab: pd.DataFrame) -> str:
    """The table of docs/accuracy.md: one line per scene, ratio +- error per observable."""
    lines = ["| scene | R_s | H | alpha | bands | results | error | " + " | ".join(OBSERVABLES) + " |",
             "|---|---|---|---|---|---|---|" + "---|" * len(OBSERVABLES)]
    keys = ["label", "split_radius", "fill_height", "disorder", "bands", "estimator"]
    for key, g in tab.groupby(keys, sort=False):
        ok = key[5] != "single_ok" or g["runs"].max() >= MIN_GRADED
        cells = {r["observable"]: (f"{r['ratio']:.2f} ± {r['ratio_err']:.2f}" if ok else "flagged")
                 for _, r in g.iterrows()}
        flagged = int(g["flagged"].max()) if "flagged" in g else 0
        est = {"single": f"single run, all ({flagged} flagged)",
               "single_ok": "single run, not flagged"}.get(key[5], f"{REPLICAS} replicas (spread)")
        lines.append(f"| {key[0]} | {key[1]} | {key[2]} | {key[3]:g} | {key[4]} | {g['runs'].max()} | "
                     f"{est} | " + " | ".join(cells.get(o, "") for o in OBSERVABLES) + " |")
    return "\n".join(lines) + "\n"


def _have(old: pd.DataFrame | None, cs: CalScene) -> frozenset:
    if old is None:
        return frozenset()
    o = old[(old["split_radius"] == cs.split_radius) & (old["fill_height"] == cs.fill_height)
            & (old["disorder"] == cs.disorder) & (old["bands"] == cs.bands)]
    return frozenset(zip(o["estimator"], o["k"].astype(int)))


def summary(tab: pd.DataFrame) -> str:
    """The numbers docs/accuracy.md states about the table, as one generated paragraph.

    Replicas: the range of their ratios and whether every row lies in ``ACCEPT``. Single
    runs: the range over all runs, the rows outside ``ACCEPT`` with their flagged counts,
    and the range over the runs not flagged (rows with at least ``MIN_GRADED`` of them), each
    with its error and run count.
    """
    rep = tab[tab["estimator"] == "replicas"].dropna(subset=["ratio"])
    one = tab[tab["estimator"] == "single"].dropna(subset=["ratio"])
    ok = tab[(tab["estimator"] == "single_ok") & (tab["runs"] >= MIN_GRADED)].dropna(
        subset=["ratio"])
    lo, hi = ACCEPT

    def where(r):
        return (f"{r['observable']} in \"{r['label']}\", R_s = {int(r['split_radius'])}, "
                f"{int(r['bands'])} bands")

    out = [f"Replicas: the ratio lies in {rep['ratio'].min():.2f}-{rep['ratio'].max():.2f} over "
           f"{len(rep)} rows, " + ("every one within" if rep["within"].all() else
                                   f"{int((~rep['within']).sum())} outside") +
           f" {lo:g}-{hi:g}."]
    bad = one[~one["within"]]
    out.append(f"Single runs, all: {one['ratio'].min():.2f}-{one['ratio'].max():.2f}" + (
        "; outside " + f"{lo:g}-{hi:g}: " + "; ".join(
            f"{where(r)}, {r['ratio']:.2f} ± {r['ratio_err']:.2f} ({int(r['flagged'])} of "
            f"{int(r['runs'])} runs flagged)" for _, r in bad.iterrows()) if len(bad) else "") + ".")
    bad = ok[~ok["within"]]
    out.append(f"Single runs not flagged ({int(ok['runs'].min())}-{int(ok['runs'].max())} runs "
               f"a row, rows with at least {MIN_GRADED}): {ok['ratio'].min():.2f}-"
               f"{ok['ratio'].max():.2f}, " + ("every one within " + f"{lo:g}-{hi:g}" if not len(bad)
                                               else "outside " + f"{lo:g}-{hi:g}: " + "; ".join(
                   f"{where(r)}, {r['ratio']:.2f} ± {r['ratio_err']:.2f} on {int(r['runs'])} runs"
                   for _, r in bad.iterrows())) + ".")
    return "**From the table** (`validation.calibration.summary`): " + " ".join(out) + "\n"


def study(form: str = "quick", out: Path | None = None, estimators=ESTIMATORS,
          merge: Path | None = None, log=print, extend: bool = False):
    """Run the study of ``form``; write its files into ``out`` (if given). Returns ``(runs, table)``.

    ``estimators`` limits the runs to some estimators; ``merge`` names an earlier
    ``calibration_runs.csv`` whose results of the other estimators are kept. With
    ``extend`` every result of ``merge`` is kept and only the runs it lacks are made (the
    seeds are per run, so a result is the same whether made now or then): raising a
    scene's ``runs`` adds runs ``k`` = old count ... new count - 1.
    """
    scenes = SCENES[form]
    t0 = time.perf_counter()
    old = read_table(merge, "calibration_runs.csv") if merge is not None else None
    runs = pd.concat([run_scene(cs, estimators, log=log,
                                have=_have(old, cs) if extend else frozenset())
                      for cs in scenes], ignore_index=True)
    if old is not None:
        keep = old if extend else old[~old["estimator"].isin(estimators)]
        runs = pd.concat([keep, runs], ignore_index=True)
    tab = table(runs, scenes)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        runs.to_csv(out / "calibration_runs.csv", index=False)
        tab.to_csv(out / "calibration.csv", index=False)
        rec = {"form": form, "version": szg.__version__, "root_seed": ROOT_SEED,
               "replicas": REPLICAS, "accept": list(ACCEPT), "wall_s": time.perf_counter() - t0,
               "scenes": [cs.__dict__ for cs in scenes],
               "command": f"python -m validation.calibration --form {form} --out {out}"}
        (out / "calibration.json").write_text(json.dumps(rec, indent=2, default=str))
    return runs, tab


def main(argv=None) -> int:
    """Run ``python -m validation.calibration ARGV`` (a damaged table: one line naming it, and 2)."""
    from shearzone_graph.cli.kit import guarded

    return guarded("python -m validation.calibration", lambda: _main(argv))


def _main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m validation.calibration",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--form", choices=sorted(SCENES), default="quick")
    p.add_argument("--out", default="out/calibration")
    p.add_argument("--only", choices=ESTIMATORS, default=None,
                   help="run one estimator; with --merge, keep the other's results")
    p.add_argument("--merge", default=None, help="an earlier calibration_runs.csv")
    p.add_argument("--extend", action="store_true",
                   help="with --merge: keep all its results and make only the runs it lacks")
    a = p.parse_args(argv)
    if a.extend and not a.merge:
        p.error("--extend needs --merge")
    est = (a.only,) if a.only else ESTIMATORS
    runs, tab = study(a.form, Path(a.out), est, Path(a.merge) if a.merge else None,
                      log=lambda s: print(s, flush=True), extend=a.extend)
    print(markdown(tab))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
