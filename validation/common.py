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

import hashlib
import json
import os
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

import shearzone_graph as szg
from shearzone_graph import Scene
from shearzone_graph.store import ResultStore
from shearzone_graph.sweep import LocalExecutor, RunSpec, run_sweep, scene_word

ROOT_SEED = 20070111  # the paper's arXiv month, as a fixed root for all validation runs


@dataclass
class Claim:
    """One published number against ours."""

    claim: str
    paper: float | str
    ours: float
    ours_err: float
    tolerance: str
    verdict: str            # "reproduced", "partly reproduced", "not reproduced"
    variant: str = "free, midpoint, stencil 8, refresh nn"
    detail: str = ""

    def to_dict(self):
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v)
                for k, v in self.__dict__.items()}


def within(ours, err, paper, tol_abs=0.0, k=2.0):
    """Verdict: |ours - paper| <= k*err + tol_abs -> reproduced; <= 2x that -> partly."""
    if not np.isfinite(ours):
        return "not reproduced"
    err = err if np.isfinite(err) else 0.0
    d = abs(ours - paper)
    lim = k * err + tol_abs
    if d <= lim:
        return "reproduced"
    if d <= 2 * lim:
        return "partly reproduced"
    return "not reproduced"


@dataclass
class Point:
    scene: Scene
    bands: int
    observe: tuple = ("omega", "occurrence", "ends", "costs")


def _spec(p: Point) -> RunSpec:
    engine = szg.fastest_engine(p.scene)
    return RunSpec(p.scene, int(p.bands), engine, ROOT_SEED, (scene_word(p.scene), 0))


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
    return rec, {k: v for k, v in got["arrays"].items() if k in ("omega", "occurrence")}


def acquire(points: list[Point], store: ResultStore, jobs: int = 1,
            log: Callable[[str], None] = print):
    """Results of all points through the sweep store (stored ones are read, the rest run).

    Each finished run is committed to the SQLite store in one transaction as it
    arrives, so an interrupted validation resumes where it stopped. Returns
    ``(table, arrays)``: a DataFrame with one row per point, in order, and a
    list of dicts of arrays.
    """
    specs = [_spec(p) for p in points]
    t0 = time.time()
    rep = run_sweep(specs, store, LocalExecutor(jobs), progress=False, source="validation")
    if rep.done:
        log(f"  ran {rep.done} of {rep.planned} points ({rep.skipped} stored) "
            f"in {time.time() - t0:.0f} s, jobs={jobs}")
    if rep.failed:
        raise RuntimeError(f"{len(rep.failed)} validation runs failed: {rep.failed[0]}")
    recs, arrs = [], []
    for sp in specs:
        rec, arr = _record(store.get(sp.key))
        recs.append(rec)
        arrs.append(arr)
    return pd.DataFrame(recs), arrs


@dataclass
class Entry:
    name: str
    title: str
    caption: str
    build: Callable        # build(form) -> list[Point]
    analyse: Callable      # analyse(form, table, arrays, outdir) -> (claims, csv_df, params)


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
              "points": len(points), "bands_total": int(sum(p.bands for p in points)),
              "compute_s": float(table["wall_s"].sum()) if "wall_s" in table else 0.0,
              "wall_s": time.time() - t0, "parameters": params,
              "claims": [c.to_dict() for c in claims]}
    (outdir / f"{e.name}.json").write_text(json.dumps(record, indent=2, default=float))
    return record
