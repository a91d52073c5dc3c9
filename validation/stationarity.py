"""Does discarding more of a run change R_c or W beyond its error?

    python -m validation.stationarity [--out DIR]

For each scene, ``K`` independent runs (seeds ``SeedSequence(ROOT_SEED, spawn_key=(w, 4, k))``)
are analysed three times: with the MSER burn-in alone (the package's rule), and with at least
a quarter and at least half of the run discarded (``Simulation.result(min_burn_in=...)``).
Per run, the shift ``X(discard) - X(MSER)`` is paired (same bands, same seed), so its mean over
runs and its error ``std / sqrt(K)`` resolve a systematic shift far below one run's error.
The table gives the shift, its significance, and the shift in units of one run's scatter
(``std`` over runs of ``X(MSER)``): a transient left in the data would show as a shift
resolved by the pairing.

Writes ``stationarity_runs.csv`` (every run and discard) and ``stationarity.csv`` (the table).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from shearzone_graph import Scene
from shearzone_graph.dynamics import Simulation
from shearzone_graph.engines import fastest_engine
from shearzone_graph.sweep import scene_word

from .common import ROOT_SEED

FRACTIONS = (0.0, 0.25, 0.5)
OBS = ("R_c", "W")


@dataclass(frozen=True)
class StatScene:
    split_radius: int
    fill_height: int
    disorder: float
    bands: int
    runs: int


SCENES = {
    "quick": (StatScene(12, 6, 0.5, 300, 6),),
    "full": (StatScene(60, 30, 0.5, 1600, 10), StatScene(150, 75, 0.5, 1600, 10)),
}


def run_scene(cs: StatScene) -> pd.DataFrame:
    sc = Scene(split_radius=cs.split_radius, fill_height=cs.fill_height, disorder=cs.disorder)
    engine = fastest_engine(sc)
    rows = []
    for k in range(cs.runs):
        ss = np.random.SeedSequence(ROOT_SEED, spawn_key=(scene_word(sc), 4, k))
        sim = Simulation(sc, engine=engine, rng=ss, observe=("omega",))
        sim.run_to(cs.bands, progress=False)
        for f in FRACTIONS:
            res = sim.result(min_burn_in=int(f * cs.bands))
            s = res.summary()
            rows.append(dict(split_radius=cs.split_radius, fill_height=cs.fill_height,
                             disorder=cs.disorder, bands=cs.bands, k=k, discard=f,
                             burn_in=res.burn_in, **{o: s[o] for o in OBS},
                             **{f"{o}_err": s[f"{o}_err"] for o in OBS}))
    return pd.DataFrame(rows)


def table(runs: pd.DataFrame) -> pd.DataFrame:
    out = []
    keys = ["split_radius", "fill_height", "disorder", "bands"]
    for key, g in runs.groupby(keys, sort=False):
        base = g[g["discard"] == 0.0].set_index("k")
        for f in FRACTIONS[1:]:
            sub = g[g["discard"] == f].set_index("k")
            for o in OBS:
                d = (sub[o] - base[o]).dropna()
                n = len(d)
                mean = float(d.mean())
                err = float(d.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
                scatter = float(base[o].std(ddof=1))
                out.append(dict(zip(keys, key), discard=f, observable=o, runs=n,
                                burn_in_mser=float(base["burn_in"].mean()),
                                burn_in=float(sub["burn_in"].mean()), shift=mean, shift_err=err,
                                significance=abs(mean) / err if err > 0 else float("nan"),
                                shift_over_scatter=abs(mean) / scatter if scatter > 0 else float("nan")))
    return pd.DataFrame(out)


def markdown(tab: pd.DataFrame) -> str:
    lines = ["| R_s | H | alpha | bands | runs | discard at least | mean burn-in (MSER -> this) "
             "| observable | shift | shift / its error | shift / one run's scatter |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in tab.itertuples():
        lines.append(f"| {r.split_radius} | {r.fill_height} | {r.disorder:g} | {r.bands} | {r.runs} "
                     f"| {r.discard:.0%} | {r.burn_in_mser:.0f} -> {r.burn_in:.0f} | {r.observable} "
                     f"| {r.shift:+.3f} ± {r.shift_err:.3f} | {r.significance:.1f} "
                     f"| {r.shift_over_scatter:.2f} |")
    return "\n".join(lines) + "\n"


def study(form: str = "full", out: Path | None = None):
    runs = pd.concat([run_scene(cs) for cs in SCENES[form]], ignore_index=True)
    tab = table(runs)
    if out is not None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        runs.to_csv(out / "stationarity_runs.csv", index=False)
        tab.to_csv(out / "stationarity.csv", index=False)
    return runs, tab


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m validation.stationarity",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--form", choices=sorted(SCENES), default="full")
    p.add_argument("--out", default="out/stationarity")
    a = p.parse_args(argv)
    _, tab = study(a.form, Path(a.out))
    print(markdown(tab))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
