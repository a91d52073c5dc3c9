"""Shared machinery of the validation entries.

An *entry* reproduces one figure or claim of the paper. It declares the
points (scenes and band counts) it needs for a ``quick`` form (small R_s, CI)
and a ``full`` form (the paper's sizes), acquires them through the sweep
store (``shearzone_graph.store``: each finished run is committed in one
transaction, so an interrupted run loses no finished point and a rerun skips
them; runs go to a local process pool), and writes

* ``<entry>.png``  the figure,
* ``<entry>.csv``  the data behind it,
* ``<entry>.json`` the numbers: parameters, seeds, version, and each claim
  compared with the published value under the tolerance stated in the entry.

Seeds: each point's seed is ``SeedSequence(ROOT_SEED, spawn_key=(w, 0))`` with
``w`` the 64-bit hash word of the point's canonical scene (as in ``shearzone
sweep``), so results depend neither on the order of points nor on scheduling.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import importlib
import numpy as np

import shearzone_graph as szg
from shearzone_graph.engines import fastest_engine
from shearzone_graph import Scene
from shearzone_graph.fits import FitQuality
from shearzone_graph.stats import replica_estimate
from shearzone_graph.store import ResultStore
from shearzone_graph.sweep import LocalExecutor, RunSpec, run_sweep, scene_word

class LazyModule:
    """A module imported on its first use.

    ``python -m validation list``, ``--help`` and the checks of the arguments need
    neither pandas nor matplotlib nor scipy.stats (about 3 s of imports); the entries
    import them when they compute. ``before`` runs just before the import.
    """

    def __init__(self, name: str, before: Callable[[], None] | None = None):
        self.__dict__.update(_name=name, _before=before, _module=None)

    def __getattr__(self, attr):
        module = self.__dict__["_module"]
        if module is None:
            if self._before is not None:
                self._before()
            module = self.__dict__["_module"] = importlib.import_module(self._name)
        return getattr(module, attr)


pd = LazyModule("pandas")

ROOT_SEED = 20070111  # the paper's arXiv month, as a fixed root for all validation runs


# Every claim is graded by one rule: our number reproduces the paper's if it lies within
# K_SIGMA total errors of it, where the total error combines the statistical error with the
# systematic errors measured for that claim (finite size, fit range, scaling exponent, ...).
K_SIGMA = 2.0
GRADES = ("reproduced", "contradicted", "unresolved", "not tested")
# * reproduced: the claim holds within K_SIGMA total errors and could have failed;
# * contradicted: the data exclude it at more than K_SIGMA total errors (an equality that
#   misses by more, a one-sided claim whose opposite is resolved); the detail gives the
#   reason: the difference, its size in total errors, and what the entry knows of its cause;
# * unresolved: the data do not decide it; the detail says what would (the total error that
#   would resolve the effect, the alternative to exclude, the systematic to measure);
# * not tested: the committed data hold no number for it (the detail says why).
# A claim must be able to fail. It is "unresolved", never "reproduced", when
# * it names an obvious alternative (beta = 1/2 against the paper's 2/3; k = 2/3, no break,
#   against "the collapse breaks") and that alternative lies within the claim's window, the
#   K_SIGMA total errors that grade it: had the alternative been measured, the claim would
#   have been graded the same (an equality: |alternative - paper| <= K_SIGMA x total; a claim
#   of a difference from the alternative: |ours - alternative| <= K_SIGMA x total), or
# * one of its systematic errors is unknown (NaN): its window is unknown, and the statistical
#   error alone never makes a claim reproduced, or
# * the entry names a reason (an exponent through two sizes has no degree of freedom and no
#   size-range systematic).
# A one-sided claim whose effect lies within K_SIGMA total errors of its threshold is
# unresolved, on either side. The claim's detail says which alternative, systematic or
# reason, and what would decide it.
# A claim decided by a fit carries that fit's FitQuality (chi^2, dof, p). A fit that its own
# chi^2 rejects (p < shearzone_graph.fits.P_REJECT = 0.05) has its statistical error scaled by
# sqrt(chi^2/dof) before grading, and the claim says "scaled". A rejected fit can take a
# "reproduced" away, never give one: such a claim is reproduced only if it is under both the
# scaled and the unscaled error (the scaled error widens an equality's window and narrows a
# one-sided claim's margin); agreement that the widening alone creates is "unresolved".


def total_error(stat: float, systematics: dict | None = None) -> float:
    """Quadrature sum of the statistical error and every measured systematic error.

    A non-finite systematic is left out of the sum (it shows in the claim's detail as
    ``nan``, and :func:`grade` makes the claim "unresolved": its window is unknown); a
    non-finite statistical error makes the total non-finite.
    """
    parts = [stat] + [abs(v) for v in (systematics or {}).values() if np.isfinite(v)]
    return float(np.sqrt(np.sum(np.square(parts))))


def unknown_systematics(systematics: dict | None) -> list[str]:
    """Names of the systematic errors that are not finite (not measured)."""
    return [k for k, v in (systematics or {}).items() if v is None or not np.isfinite(v)]


def _alt_text(name: str, value: float) -> str:
    return f"{name} = {value:.4g}" if name else f"{value:.4g}"


def _undecided(verdict: str, systematics: dict, reasons: list[str],
               decide: str = "") -> tuple[str, str]:
    """The verdict after the rule of decisiveness (beside ``GRADES``) and its phrase.

    ``reasons`` are the entry's and the alternatives' reasons; an unknown systematic adds
    one (and makes any verdict unresolved: a larger error could change it). ``decide`` says
    what would decide the claim; the caller passes only the reasons that apply.
    """
    unknown = unknown_systematics(systematics)
    if unknown:
        reasons = [f"systematic unknown ({', '.join(unknown)} is nan): the window is unknown, "
                   "and the statistical error alone cannot decide the claim"] + list(reasons)
        return "unresolved", "unresolved: " + "; ".join(reasons) + (
            f"; decided by measuring {', '.join(unknown)}")
    if reasons and verdict == "reproduced":
        return "unresolved", "unresolved: " + "; ".join(reasons) + (f"; {decide}" if decide
                                                                    else "")
    return verdict, ""


def _needed(d: float, tot: float) -> str:
    """What resolves an effect ``d`` at ``K_SIGMA``: the total error it needs, against now."""
    if not np.isfinite(d) or d == 0:
        return f"no total error resolves an effect of 0 (now {tot:.2g})"
    return (f"resolving it at {K_SIGMA:g} total errors needs a total error below "
            f"{abs(d) / K_SIGMA:.2g} (now {tot:.2g}, {tot * K_SIGMA / abs(d):.1f} times that)")


@dataclass
class Claim:
    """One published statement against our number, graded by :func:`grade`.

    ``difference`` is ours minus the reference (for a one-sided claim: the distance
    from the threshold, positive on the claimed side) and ``significance`` is that
    difference in units of ``total_err``.
    """

    claim: str
    paper: float | str
    ours: float
    ours_err: float
    tolerance: str
    verdict: str
    variant: str = "free, midpoint, stencil 8, refresh nn"
    detail: str = ""
    systematics: dict = field(default_factory=dict)
    total_err: float = float("nan")
    difference: float = float("nan")
    significance: float = float("nan")
    fit: dict = field(default_factory=dict)

    def to_dict(self):
        def clean(v):
            if isinstance(v, dict):
                return {k: clean(x) for k, x in v.items()}
            if isinstance(v, (float, np.floating)):
                return float(v) if np.isfinite(v) else None
            return v
        return {k: clean(v) for k, v in self.__dict__.items()}


def _syst_text(systematics: dict) -> str:
    return "".join(f", {k} {v:.2g}" for k, v in systematics.items())


def _fit_record(stat: float, fit: FitQuality | None) -> tuple[float, dict, str]:
    """The statistical error to grade with, the claim's ``fit`` record, and its phrase."""
    if fit is None:
        return float(stat), {}, ""
    rec = dict(fit.to_dict(), stat_unscaled=float(stat))
    if fit.rejected:
        return (float(stat) * fit.scale, rec, f"deciding fit {fit.text()}: stat error scaled by "
                f"sqrt(chi2/dof) = {fit.scale:.2f} (unscaled {stat:.2g})")
    return float(stat), rec, f"deciding fit {fit.text()}"


def _judge(stat: float, stat0: float, systematics: dict, fit: FitQuality | None,
           distance: Callable[[float], float], passes: Callable[[float], bool]):
    """Total error, significance and verdict under the rule of a rejected fit (see K_SIGMA)."""
    tot = total_error(stat, systematics)
    sig = distance(tot)
    verdict = "reproduced" if passes(sig) else "contradicted"
    note = ""
    if verdict == "reproduced" and fit is not None and fit.rejected:
        sig0 = distance(total_error(stat0, systematics))
        if not passes(sig0):
            verdict = "unresolved"
            note = (f"unresolved: reproduced only with the scaled error ({sig0:.1f} total "
                    "errors unscaled): a rejected fit cannot make a claim reproduced; decided "
                    "by a fit that its own chi2 accepts")
    return tot, sig, verdict, note


def grade(claim: str, ours: float, stat: float, paper: float, systematics: dict | None = None,
          detail: str = "", paper_label=None, fit: FitQuality | None = None,
          alternatives: dict | None = None, undecided: str = "", **kw) -> Claim:
    """Grade ``ours`` against the published ``paper`` value.

    ``reproduced`` if ``|ours - paper| <= K_SIGMA * total``, ``contradicted`` otherwise (the
    detail gives the difference and its significance), ``not tested`` if there is no
    finite number or no finite error to judge it with. ``fit``: the quality of the fit
    that gives ``ours``; a rejected one has ``stat`` scaled, and cannot by that scaling
    make the claim reproduced (the rule beside ``K_SIGMA``). ``alternatives``: ``{name:
    value}`` of the obvious alternatives; a claim whose window ``paper +- K_SIGMA x total``
    holds one is "unresolved", as is one with an unknown (NaN) systematic or an
    ``undecided`` reason (the rule beside ``GRADES``).
    """
    systematics = dict(systematics or {})
    stat0 = float(stat)
    stat, fit_rec, fit_text = _fit_record(stat0, fit)
    label = paper if paper_label is None else paper_label
    tol = f"|ours - paper| <= {K_SIGMA:g} x total error"
    tot = total_error(stat, systematics)
    if not (np.isfinite(ours) and np.isfinite(tot)):
        return Claim(claim, label, float(ours), float(stat), tol, "not tested",
                     detail="; ".join(t for t in (detail, fit_text) if t),
                     systematics=systematics, fit=fit_rec, **kw)
    d = float(ours - paper)
    tot, sig, verdict, note = _judge(
        stat, stat0, systematics, fit,
        lambda t: abs(d) / t if t > 0 else (0.0 if d == 0 else float("inf")),
        lambda s: s <= K_SIGMA)
    text = (f"difference {d:+.3g} = {sig:.1f} total errors (total {tot:.2g}: stat {stat:.2g}"
            f"{_syst_text(systematics)})")
    lo, hi = paper - K_SIGMA * tot, paper + K_SIGMA * tot
    inside = {n: v for n, v in (alternatives or {}).items() if lo <= v <= hi}
    reasons = [f"the alternative {_alt_text(n, v)} lies within the window paper +- "
               f"{K_SIGMA:g} x total = [{lo:.4g}, {hi:.4g}]: the claim cannot exclude it"
               for n, v in inside.items()]
    decide = ""
    if inside:
        gap = min(abs(v - paper) for v in inside.values())
        decide = (f"telling them apart needs a total error below {gap / (2 * K_SIGMA):.2g} "
                  f"(now {tot:.2g})")
    verdict, why = _undecided(verdict, systematics, reasons + ([undecided] if undecided else []),
                              decide)
    if verdict == "contradicted" and not why:
        why = f"contradicted: ours lies {sig:.1f} total errors from the paper's value"
    return Claim(claim, label, float(ours), float(stat), tol, verdict,
                 detail="; ".join(t for t in (why, text, fit_text, note, detail) if t),
                 systematics=systematics, total_err=tot, difference=d, significance=sig,
                 fit=fit_rec, **kw)


def grade_exceeds(claim: str, ours: float, stat: float, threshold: float,
                  systematics: dict | None = None, detail: str = "", below: bool = False,
                  paper_label=None, fit: FitQuality | None = None, undecided: str = "",
                  **kw) -> Claim:
    """Grade a one-sided claim: ``ours > threshold`` (``below``: ``ours < threshold``).

    ``reproduced`` only if ours lies more than ``K_SIGMA`` total errors on the claimed
    side; ``contradicted`` if it lies more than that on the other side; ``unresolved``
    between (the detail gives the total error that would resolve it). ``fit``,
    ``undecided`` and an unknown systematic as in :func:`grade`. (A claim that ours differs
    from an alternative value is :func:`grade_apart`.)
    """
    systematics = dict(systematics or {})
    stat0 = float(stat)
    stat, fit_rec, fit_text = _fit_record(stat0, fit)
    tot = total_error(stat, systematics)
    label = paper_label if paper_label is not None else f"{'<' if below else '>'} {threshold:g}"
    tol = (f"ours {'below' if below else 'above'} {threshold:g} by more than {K_SIGMA:g} x "
           "total error")
    if not (np.isfinite(ours) and np.isfinite(tot)):
        return Claim(claim, label, float(ours), float(stat), tol, "not tested",
                     detail="; ".join(t for t in (detail, fit_text) if t),
                     systematics=systematics, fit=fit_rec, **kw)
    d = float(threshold - ours) if below else float(ours - threshold)
    tot, sig, verdict, note = _judge(
        stat, stat0, systematics, fit,
        lambda t: d / t if t > 0 else (0.0 if d == 0 else float("inf") * np.sign(d)),
        lambda s: s > K_SIGMA)
    text = (f"{'below' if below else 'above'} the threshold by {d:+.3g} = {sig:+.1f} total "
            f"errors (total {tot:.2g}: stat {stat:.2g}{_syst_text(systematics)})")
    verdict, why = _undecided(verdict, systematics, [undecided] if undecided else [])
    if verdict == "contradicted" and not why:
        if sig < -K_SIGMA:
            why = (f"contradicted: ours lies on the other side of {threshold:g}, "
                   f"{-sig:.1f} total errors from it")
        else:
            verdict = "unresolved"
            why = f"unresolved: the effect is {sig:+.1f} total errors; " + _needed(d, tot)
    return Claim(claim, label, float(ours), float(stat), tol, verdict,
                 detail="; ".join(t for t in (why, text, fit_text, note, detail) if t),
                 systematics=systematics, total_err=tot, difference=d, significance=sig,
                 fit=fit_rec, **kw)


def grade_apart(claim: str, ours: float, stat: float, alternative: float, name: str = "",
                systematics: dict | None = None, detail: str = "", paper_label=None,
                fit: FitQuality | None = None, undecided: str = "", **kw) -> Claim:
    """Grade a claim that ``ours`` differs from the ``alternative`` (``name`` says what it
    stands for, e.g. "k = 2/3 (no break)").

    ``reproduced`` if ``|ours - alternative| > K_SIGMA * total`` (under the scaled and the
    unscaled error of a rejected fit, as in :func:`grade`); otherwise the alternative lies
    within the window ``ours +- K_SIGMA x total`` and the claim is "unresolved": the data
    do not exclude the alternative, and a difference smaller than the window is not
    resolved (the claim names no size of the difference that could contradict it).
    ``difference`` is ``ours - alternative``, ``significance`` its size in total errors.
    """
    systematics = dict(systematics or {})
    stat0 = float(stat)
    stat, fit_rec, fit_text = _fit_record(stat0, fit)
    tot = total_error(stat, systematics)
    label = paper_label if paper_label is not None else f"!= {alternative:.4g}"
    tol = f"|ours - {alternative:.4g}| > {K_SIGMA:g} x total error"
    if not (np.isfinite(ours) and np.isfinite(tot)):
        return Claim(claim, label, float(ours), float(stat), tol, "not tested",
                     detail="; ".join(t for t in (detail, fit_text) if t),
                     systematics=systematics, fit=fit_rec, **kw)
    d = float(ours - alternative)
    tot, sig, verdict, note = _judge(
        stat, stat0, systematics, fit,
        lambda t: abs(d) / t if t > 0 else (0.0 if d == 0 else float("inf")),
        lambda s: s > K_SIGMA)
    reasons = []
    decide = ""
    if verdict != "reproduced":
        lo, hi = ours - K_SIGMA * tot, ours + K_SIGMA * tot
        reasons.append(f"the alternative {_alt_text(name, alternative)} lies within the window "
                       f"ours +- {K_SIGMA:g} x total = [{lo:.4g}, {hi:.4g}]: the data do not "
                       "exclude it")
        decide = _needed(d, tot)
        verdict = "reproduced"   # the reasons below make it unresolved
    verdict, why = _undecided(verdict, systematics, reasons + ([undecided] if undecided else []),
                              decide)
    text = (f"ours - alternative {d:+.3g} = {sig:.1f} total errors (total {tot:.2g}: stat "
            f"{stat:.2g}{_syst_text(systematics)})")
    return Claim(claim, label, float(ours), float(stat), tol, verdict,
                 detail="; ".join(t for t in (why, text, fit_text, note, detail) if t),
                 systematics=systematics, total_err=tot, difference=d, significance=sig,
                 fit=fit_rec, **kw)


def not_tested(claim: str, paper, why: str, **kw) -> Claim:
    """A claim of the paper that this validation does not measure, and why."""
    return Claim(claim, paper, float("nan"), float("nan"), "", "not tested", detail=why, **kw)


@dataclass
class Point:
    """A scene run as ``replicas`` independent runs of ``bands`` bands each.

    The point's numbers are the replica means; their errors are the replicas' spread
    (``shearzone_graph.stats.replica_estimate``), the estimator whose calibration
    ``validation/calibration.py`` measures. With ``replicas = 1`` the errors are the
    single run's block jackknife.
    """

    scene: Scene
    bands: int
    observe: tuple = ("omega", "occurrence", "ends", "costs")
    replicas: int = 1


def _specs(p: Point) -> list[RunSpec]:
    engine = fastest_engine(p.scene)
    w = scene_word(p.scene)
    return [RunSpec(p.scene, int(p.bands), engine, ROOT_SEED, (w, r), r) for r in range(p.replicas)]


HEADLINE = ("R_c", "W", "h_top", "W_c", "m")


def _record(got: dict) -> tuple[dict, dict]:
    res = got["result"]
    rec = dict(res["summary"])
    sc = res["scene"]
    rec.update(sc)
    rec.update({"H_over_Rs": sc["fill_height"] / sc["split_radius"], "engine": res["engine"],
                "wall_s": got.get("wall_seconds") or float("nan"),
                "tau_open": res["tau_int"].get("open"), "tau_end_r": res["tau_int"].get("end_r"),
                "tau_cost": res["tau_int"].get("cost"), "n_blocks": res["n_blocks"],
                "block_len": res["block_len"], "seed_entropy": res["seed"]["entropy"],
                "seed_spawn_key": res["seed"]["spawn_key"], "version": res["version"],
                "bands_used": res.get("bands_used"), "notes": "; ".join(res["notes"])})
    for where in ("surface", "axis"):   # the erf fit's own test (chi^2 against the blocks)
        f = res.get(where) or {}
        rec[f"{where}_chi2"], rec[f"{where}_dof"], rec[f"{where}_p"] = (
            f.get("chi2"), f.get("dof"), f.get("p"))
    if got["arrays"].get("mean_xi") is not None:   # the per-band mean strength
        rec["mean_xi"] = np.asarray(got["arrays"]["mean_xi"], dtype=float)
    return rec, {k: v for k, v in got["arrays"].items() if k in ("omega", "occurrence")}


def _combine(recs: list[dict], arrs: list[dict]) -> tuple[dict, dict]:
    """One point from its replicas: means and spreads of the headline numbers."""
    if len(recs) == 1:
        return recs[0], arrs[0]
    out = dict(recs[0])
    for k in HEADLINE:
        mean, err, n = replica_estimate([r[k] for r in recs])
        out[k], out[f"{k}_err"], out[f"{k}_n"] = mean, err, n
        within = np.array([np.nan if r[f"{k}_err"] is None else r[f"{k}_err"] for r in recs],
                          dtype=float)
        out[f"{k}_within_err"] = float(np.sqrt(np.nansum(within ** 2)) / max(n, 1))
    for k in ("surface_status", "axis_status"):
        st = sorted({r[k] for r in recs})
        out[k] = st[0] if len(st) == 1 else "+".join(st)
    out["stationary"] = all(r["stationary"] for r in recs)
    for where in ("surface", "axis"):   # the worst replica's fit: the smallest p
        ps = [np.nan if r.get(f"{where}_p") is None else r[f"{where}_p"] for r in recs]
        out[f"{where}_p"] = float(np.nanmin(ps)) if np.isfinite(ps).any() else float("nan")
        out.pop(f"{where}_chi2", None)
        out.pop(f"{where}_dof", None)
    for k in ("bands", "burn_in", "bands_used", "wall_s"):
        out[k] = float(np.nansum([r[k] if r[k] is not None else np.nan for r in recs]))
    for k in ("bands", "burn_in", "bands_used"):
        out[k] = int(out[k])
    out["wall_fraction"] = float(np.nanmean([r["wall_fraction"] for r in recs]))
    for k in ("tau_open", "tau_end_r", "tau_cost"):
        out[k] = float(np.nanmean([np.nan if r[k] is None else r[k] for r in recs]))
    out["replicas"] = len(recs)
    out["notes"] = " | ".join(r["notes"] for r in recs if r["notes"])
    w = np.array([r["bands_used"] or 1 for r in recs], dtype=float)
    arr = {k: sum(wi * a[k] for wi, a in zip(w, arrs)) / w.sum() for k in arrs[0]}
    return out, arr


def acquire(points: list[Point], store: ResultStore, jobs: int = 1,
            log: Callable[[str], None] = print):
    """Results of all points through the sweep store (stored ones are read, the rest run).

    Each finished run is committed to the SQLite store in one transaction as it
    arrives, so an interrupted validation resumes where it stopped. Returns
    ``(table, arrays)``: a DataFrame with one row per point, in order (replicas
    combined), and a list of dicts of arrays (replica averages weighted by bands).
    """
    scenes = [p.scene for p in points]
    if len(set(scenes)) != len(scenes):
        dup = next(s for s in scenes if scenes.count(s) > 1)
        raise ValueError(f"the grid lists the scene R_s={dup.split_radius}, H={dup.fill_height}, "
                         f"alpha={dup.disorder} twice")
    per_point = [_specs(p) for p in points]
    specs = [s for ss in per_point for s in ss]
    t0 = time.time()
    # a bar over the runs on a terminal (stderr), none in logs and tests
    rep = run_sweep(specs, store, LocalExecutor(jobs), progress=None, source="validation")
    if rep.done:
        log(f"  ran {rep.done} of {rep.planned} runs ({rep.skipped} stored) "
            f"in {time.time() - t0:.0f} s, jobs={jobs}")
    if rep.failed:
        raise RuntimeError(f"{len(rep.failed)} validation runs failed: {rep.failed[0]}")
    recs, arrs = [], []
    for ss in per_point:
        got = [_record(store.get(sp.key)) for sp in ss]
        rec, arr = _combine([g[0] for g in got], [g[1] for g in got])
        recs.append(rec)
        arrs.append(arr)
    return pd.DataFrame(recs), arrs


@dataclass
class Entry:
    name: str
    title: str
    caption: str
    build: Callable        # build(form) -> list[Point]
    analyse: Callable      # analyse(form, table, arrays, outdir) -> (claims, csv_df, params);
    #                        outdir None: the claims alone, no figure


REGISTRY: dict[str, Entry] = {}


def entry(name, title, caption):
    def deco(cls_or_pair):
        build, analyse = cls_or_pair
        REGISTRY[name] = Entry(name, title, caption, build, analyse)
        return cls_or_pair
    return deco


def run_entry(e: Entry, form: str, outdir: Path, jobs: int, store: ResultStore, log=print) -> dict:
    t0 = time.time()
    points = e.build(form)
    table, arrays = acquire(points, store, jobs=jobs, log=log)
    claims, csv_df, params = e.analyse(form, table, arrays, outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    csv_df.to_csv(outdir / f"{e.name}.csv", index=False)
    record = {"entry": e.name, "title": e.title, "caption": e.caption, "form": form,
              "version": szg.__version__, "root_seed": ROOT_SEED,
              "points": len(points), "runs": int(sum(p.replicas for p in points)),
              "bands_total": int(sum(p.bands * p.replicas for p in points)),
              "compute_s": float(table["wall_s"].sum()) if "wall_s" in table else 0.0,
              "wall_s": time.time() - t0, "parameters": params,
              "claims": [c.to_dict() for c in claims]}
    (outdir / f"{e.name}.json").write_text(json.dumps(record, indent=2, default=float))
    return record
