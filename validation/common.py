"""Shared machinery of the validation entries.

An *entry* reproduces one figure or claim of the paper. It declares the
points (scenes and band counts) it needs for a ``quick`` form (small R_s, CI)
and a ``full`` form (the paper's sizes), acquires them through a resumable
per-point cache (each finished point is written atomically, so an interrupted
run loses no finished point and a rerun skips them), and writes

* ``<entry>.png``  the figure,
* ``<entry>.csv``  the data behind it,
* ``<entry>.json`` the numbers: parameters, seeds, version, and each claim
  compared with the published value under the tolerance stated in the entry.

Seeds: each point's seed is ``SeedSequence(root, spawn_key=(k,))`` with ``k``
derived from a hash of the point's canonical scene and band count, so results
depend neither on the order of points nor on scheduling.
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
from shearzone_graph import Scene, simulate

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


def point_key(scene: Scene, bands: int, engine: str) -> str:
    canon = json.dumps({"scene": scene.to_dict(), "bands": int(bands), "engine": engine,
                        "root": ROOT_SEED}, sort_keys=True)
    return hashlib.sha256(canon.encode()).hexdigest()[:20]


def point_seed(scene: Scene, bands: int) -> np.random.SeedSequence:
    canon = json.dumps({"scene": scene.to_dict(), "bands": int(bands)}, sort_keys=True)
    k = int(hashlib.sha256(canon.encode()).hexdigest()[:12], 16)
    return np.random.SeedSequence(ROOT_SEED, spawn_key=(k,))


def _run_point(args):
    scene_dict, bands, engine, observe = args
    scene = Scene.from_dict(scene_dict)
    t0 = time.perf_counter()
    res = simulate(scene, bands=bands, engine=engine, rng=point_seed(scene, bands),
                   observe=observe, progress=False)
    wall = time.perf_counter() - t0
    rec = res.summary()
    rec.update(scene.to_dict())
    rec.update({"H_over_Rs": scene.fill_height / scene.split_radius, "engine": res.engine,
                "wall_s": wall, "tau_open": res.tau_int.get("open"),
                "tau_end_r": res.tau_int.get("end_r"), "tau_cost": res.tau_int.get("cost"),
                "n_blocks": res.n_blocks, "block_len": res.block_len,
                "seed_entropy": res.seed["entropy"], "seed_spawn_key": res.seed["spawn_key"],
                "version": res.version, "notes": "; ".join(res.notes)})
    arrays = {}
    if res.omega is not None:
        arrays["omega"] = res.omega.astype(np.float32)
    if res.occurrence is not None:
        arrays["occurrence"] = res.occurrence.astype(np.float32)
    return rec, arrays


@dataclass
class Point:
    scene: Scene
    bands: int
    observe: tuple = ("omega", "occurrence", "ends", "costs")


class Cache:
    """One JSON (+ npz for fields) per finished point, written atomically."""

    def __init__(self, folder: Path):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)

    def paths(self, key):
        return self.folder / f"{key}.json", self.folder / f"{key}.npz"

    def get(self, key):
        js, nz = self.paths(key)
        if not js.exists():
            return None
        rec = json.loads(js.read_text())
        arrays = {}
        if nz.exists():
            with np.load(nz) as z:
                arrays = {k: z[k] for k in z.files}
        return rec, arrays

    def put(self, key, rec, arrays):
        js, nz = self.paths(key)
        if arrays:
            tmp = nz.with_suffix(".npz.tmp")
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays)
            os.replace(tmp, nz)
        tmp = js.with_suffix(".json.tmp")
        tmp.write_text(json.dumps(rec, default=float))
        os.replace(tmp, js)   # the JSON lands last: its presence means the point is complete


def acquire(points: list[Point], cache: Cache, jobs: int = 1, engine: str = "auto",
            log: Callable[[str], None] = print):
    """Results of all points (cached ones read, the rest run, in parallel if ``jobs > 1``).

    Returns ``(table, arrays)``: a DataFrame with one row per point in the
    order given and a list of dicts of arrays.
    """
    todo, out = [], {}
    for i, p in enumerate(points):
        eng = szg.fastest_engine(p.scene) if engine == "auto" else engine
        key = point_key(p.scene, p.bands, eng)
        got = cache.get(key)
        if got is not None:
            out[i] = got
        else:
            todo.append((i, key, (p.scene.to_dict(), p.bands, eng, p.observe)))
    if todo:
        log(f"  running {len(todo)} of {len(points)} points ({len(points) - len(todo)} cached), "
            f"jobs={jobs}")
    t0 = time.time()
    if jobs > 1 and len(todo) > 1:
        with ProcessPoolExecutor(max_workers=jobs) as ex:
            futs = {ex.submit(_run_point, a): (i, key) for i, key, a in todo}
            for n, f in enumerate(as_completed(futs), 1):
                i, key = futs[f]
                rec, arrays = f.result()
                cache.put(key, rec, arrays)
                out[i] = (rec, arrays)
                log(f"  [{n}/{len(todo)}] R_s={rec['split_radius']} H={rec['fill_height']} "
                    f"alpha={rec['disorder']} {rec['wall_s']:.1f}s (elapsed {time.time() - t0:.0f}s)")
    else:
        for n, (i, key, a) in enumerate(todo, 1):
            rec, arrays = _run_point(a)
            cache.put(key, rec, arrays)
            out[i] = (rec, arrays)
            log(f"  [{n}/{len(todo)}] R_s={rec['split_radius']} H={rec['fill_height']} "
                f"alpha={rec['disorder']} {rec['wall_s']:.1f}s")
    recs = [out[i][0] for i in range(len(points))]
    arrs = [out[i][1] for i in range(len(points))]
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


def run_entry(e: Entry, form: str, outdir: Path, jobs: int, cache: Cache, log=print) -> dict:
    t0 = time.time()
    points = e.build(form)
    table, arrays = acquire(points, cache, jobs=jobs, log=log)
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
