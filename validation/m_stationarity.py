"""Is m at the Fig. 5 transition stationary at R_s >= 600?  Long runs against the replicas.

    python -m validation.m_stationarity run [--only TAG ...]    # the long runs, one by one
    python -m validation.m_stationarity report                  # the comparison table

The design is fixed here, before any run (it is not changed by what the runs show):

* points: R_s = 600, H = 444 (H/R_s = 0.74) and R_s = 1200, H = 888 and 900 (0.74, 0.75),
  alpha = 0, the Fig. 5 variant, engine and observables (``validation.entries.fig5_build``);
* each long run has ``LONG = 48 000`` bands, four times the 12 000 of the committed Fig. 5
  replicas (``docs/figures/validation/fig5_runs.csv``);
* ``K = 3`` long runs at R_s = 600 and ``K = 2`` at each R_s = 1200 point, seeded
  ``SeedSequence(ROOT_SEED, spawn_key=(w, 7, k))`` (``w`` the scene's word), a stream no
  Fig. 5 replica uses;
* per run: m over its kept bands with the package's estimator (MSER burn-in, block errors),
  m over the first and the second half of those kept bands, and the integrated times of the
  per-band series (``open_share``, ``mean_xi``, ``cost``, ``end_r``) over the kept bands, to
  name the slow variable.

The report compares, per point, the mean m of the long runs with the mean m of the
12 000-band replicas (difference in combined errors; a transient bias of the short runs
would show as a resolved difference), and the second half against the first (a drift left
after the burn-in would show there). Runs go in the order of the list, the cheap R_s = 600
runs first; each finished run is one row of ``m_stationarity_runs.csv`` and its per-band
series an ``.npz`` beside it, so an interrupted campaign loses only the run in progress
(which resumes from its checkpoint in ``--work``).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from shearzone_graph import Scene
from shearzone_graph.dynamics import Simulation
from shearzone_graph.engines import fastest_engine
from shearzone_graph.stats import integrated_time
from shearzone_graph.sweep import scene_word

from .common import ROOT_SEED
from .schema import read_table

LONG = 48_000
STREAM = 7
#: (R_s, H, long runs): the design.
DESIGN = ((600, 444, 3), (1200, 888, 2), (1200, 900, 2))
DATA = Path(__file__).resolve().parent.parent / "docs" / "figures" / "validation"
RUNS = DATA / "m_stationarity_runs.csv"
SERIES_DIR = DATA / "m_stationarity"
SLOW = ("open_share", "mean_xi", "cost", "end_r")


def scene(rs: int, h: int) -> Scene:
    return Scene(split_radius=rs, fill_height=h, disorder=0.0)


def plan():
    return [(rs, h, k) for rs, h, n in DESIGN for k in range(n)]


def tag(rs, h, k) -> str:
    return f"R{rs}_H{h}_k{k}"


def _half_m(open_share: np.ndarray) -> tuple[float, float, float, float]:
    """m of each half of the kept bands, each with the error from its own tau_int."""
    out = []
    for part in np.array_split(open_share, 2):
        tau = integrated_time(part)
        tau = tau if np.isfinite(tau) and tau > 0.5 else 0.5
        out += [float(part.mean()), float(part.std(ddof=1) * np.sqrt(2 * tau / len(part)))]
    return tuple(out)


def run_one(rs: int, h: int, k: int, work: Path) -> dict:
    sc = scene(rs, h)
    ckpt = work / f"{tag(rs, h, k)}.ckpt"
    seed = np.random.SeedSequence(ROOT_SEED, spawn_key=(scene_word(sc), STREAM, k))
    t0 = time.perf_counter()
    if ckpt.exists():
        sim = Simulation.load(str(ckpt), engine=fastest_engine(sc))
    else:
        sim = Simulation(sc, engine=fastest_engine(sc), rng=seed, observe=("omega",))
    sim.run_to(LONG, progress=False, checkpoint=str(ckpt), checkpoint_every=120.0)
    res = sim.result()
    series = {s: np.asarray(sim.state.series[s], float) for s in SLOW}
    kept = slice(int(res.burn_in), None)
    m1, e1, m2, e2 = _half_m(series["open_share"][kept])
    taus = {f"tau_{s}": float(integrated_time(series[s][kept])) for s in SLOW}
    SERIES_DIR.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(SERIES_DIR / f"{tag(rs, h, k)}.npz",
                        open_share=series["open_share"].astype(np.float32),
                        mean_xi=series["mean_xi"].astype(np.float32))
    row = {"split_radius": rs, "fill_height": h, "x": h / rs, "k": k, "bands": LONG,
           "burn_in": int(res.burn_in), "bands_used": int(res.bands_used),
           "m": float(res.m), "m_err": float(res.m_err), "stationary": bool(res.stationary),
           "m_first": m1, "m_first_err": e1, "m_second": m2, "m_second_err": e2, **taus,
           "engine": res.engine, "version": res.version,
           "wall_s": time.perf_counter() - t0}
    return row


def _append(row: dict) -> None:
    old = read_table(RUNS, 'm_stationarity_runs.csv') if RUNS.exists() else pd.DataFrame()
    new = pd.concat([old, pd.DataFrame([row])], ignore_index=True)
    RUNS.write_text(new.to_csv(index=False))


def done_tags() -> set:
    if not RUNS.exists():
        return set()
    d = read_table(RUNS, "m_stationarity_runs.csv")
    return {tag(int(r.split_radius), int(r.fill_height), int(r.k)) for r in d.itertuples()}


def report() -> pd.DataFrame:
    d = read_table(RUNS, "m_stationarity_runs.csv")
    reps = read_table(DATA / "fig5_runs.csv")
    rows = []
    for (rs, h), g in d.groupby(["split_radius", "fill_height"]):
        r = reps[(reps.split_radius == rs) & (reps.fill_height == h)]
        n, nr = len(g), len(r)
        m_long = g.m.mean()
        e_long = g.m.std(ddof=1) / np.sqrt(n) if n > 1 else float(g.m_err.iloc[0])
        m_short = r.m.mean()
        e_short = r.m.std(ddof=1) / np.sqrt(nr)
        diff = g.m_second - g.m_first
        diff_err = np.sqrt(g.m_first_err ** 2 + g.m_second_err ** 2)
        rows.append({"split_radius": rs, "fill_height": h, "long_runs": n,
                     "m_long": m_long, "m_long_err": e_long,
                     "replicas_12000": nr, "m_12000": m_short, "m_12000_err": e_short,
                     "long_minus_12000_sigma": (m_long - m_short) / np.hypot(e_long, e_short),
                     "second_minus_first": diff.mean(),
                     "second_minus_first_sigma": diff.sum() / np.sqrt((diff_err ** 2).sum()),
                     "slowest": max(SLOW, key=lambda s: g[f"tau_{s}"].mean()),
                     **{f"tau_{s}": g[f"tau_{s}"].mean() for s in SLOW}})
    return pd.DataFrame(rows)


def main(argv=None) -> int:
    from shearzone_graph.cli.kit import Parser, guarded

    prog = "python -m validation.m_stationarity"
    return guarded(prog, lambda: _work(Parser(prog=prog, description=__doc__.splitlines()[0]),
                                       argv))


def _work(ap, argv) -> int:
    ap.add_argument("what", choices=("run", "report", "plan"))
    ap.add_argument("--only", nargs="*", default=None, help="run only these tags (R600_H444_k0 ...)")
    ap.add_argument("--work", type=Path, default=Path("out/m_stationarity"),
                    help="where the runs' checkpoints live (default out/m_stationarity)")
    a = ap.parse_args(argv)
    if a.what == "report":
        print(report().to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        return 0
    todo = [p for p in plan() if tag(*p) not in done_tags()
            and (a.only is None or tag(*p) in a.only)]
    if a.what == "plan":
        for p in todo:
            print(tag(*p), LONG, "bands")
        return 0
    a.work.mkdir(parents=True, exist_ok=True)
    for i, p in enumerate(todo, 1):
        row = run_one(*p, a.work)
        _append(row)
        print(f"[{i}/{len(todo)}] {tag(*p)}: m = {row['m']:.4f} +- {row['m_err']:.4f}, "
              f"halves {row['m_first']:.4f} / {row['m_second']:.4f}, burn-in {row['burn_in']}, "
              f"{row['wall_s']:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
