"""Add an entry's new grid points to its committed data, without rerunning the old ones.

    python -m validation.extend NAME --form full [--store FILE] [--jobs N] [--src DIR] [--out DIR]

The entry's grid (``build(form)``) is compared with its committed table
(``--src/NAME.csv``, by default ``docs/figures/validation``): the points whose scene
(R_s, H and, where the table has it, alpha) is not in the table are acquired through
the sweep store ``--store`` (run, or read if stored there), their rows are appended
to the committed ones, and the entry's own ``analyse`` grades the whole table and
writes ``NAME.csv``, ``NAME.json`` and ``NAME.png`` into ``--out`` (default
``--src``). The JSON's run record adds the new points, runs, bands and compute time
to the committed record. ``python -m validation.regrade NAME`` then recomputes every
claim from the committed CSV alone, as for any entry.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from shearzone_graph.store import ResultStore

from . import entries  # noqa: F401  (registers the entries)
from .common import REGISTRY, ROOT_SEED, acquire
from .regrade import DOCS_DATA, read_table, write_entry
from .schema import read_record

KEYS = ("split_radius", "fill_height", "disorder")


def _key(values: dict, keys) -> tuple:
    return tuple(round(float(values[k]), 9) for k in keys)


def missing_points(name: str, form: str, table: pd.DataFrame) -> list:
    """The points of the entry's grid whose scene is not a row of ``table``."""
    keys = [k for k in KEYS if k in table]
    have = {_key(r, keys) for r in table[keys].to_dict("records")}
    return [p for p in REGISTRY[name].build(form)
            if _key({k: getattr(p.scene, k) for k in keys}, keys) not in have]


def extend(name: str, form: str, store: ResultStore, src: Path = DOCS_DATA,
           out: Path | None = None, jobs: int = 1, log=print) -> dict:
    e = REGISTRY[name]
    src = Path(src)
    out = Path(out) if out is not None else src
    old = read_table(src, name)
    new = missing_points(name, form, old)
    if not new:
        log(f"{name}: the committed table already holds every point of the {form} grid")
    table, arrays = (acquire(new, store, jobs=jobs, log=log) if new else (pd.DataFrame(), []))
    both = pd.concat([old, table], ignore_index=True, sort=False)
    claims, csv_df, params = e.analyse(form, both, None, out)
    rec_path = src / f"{name}.json"
    rec = read_record(rec_path) if rec_path.exists() else {
        "entry": name, "title": e.title, "caption": e.caption, "form": form, "points": 0,
        "runs": 0, "bands_total": 0, "compute_s": 0.0, "root_seed": ROOT_SEED}
    runs = int(sum(p.replicas for p in new))
    rec.update({"points": int(rec["points"]) + len(new),
                "runs": int(rec.get("runs", rec["points"])) + runs,
                "bands_total": int(rec["bands_total"]) + int(sum(p.bands * p.replicas for p in new)),
                "compute_s": float(rec["compute_s"]) + (float(table["wall_s"].sum()) if len(table)
                                                        else 0.0),
                "parameters": params, "claims": [c.to_dict() for c in claims]})
    if new:
        rec["extended_with"] = [
            dict(split_radius=p.scene.split_radius, fill_height=p.scene.fill_height,
                 disorder=p.scene.disorder, bands=p.bands, replicas=p.replicas,
                 compute_s=float(w))
            for p, w in zip(new, table["wall_s"])] + rec.get("extended_with", [])
    write_entry(out, name, csv_df, rec)
    return rec


def main(argv=None) -> int:
    from shearzone_graph.cli.kit import guarded

    prog = "python -m validation.extend"
    return guarded(prog, lambda: _work(prog, argv))


def _work(prog, argv) -> int:
    from shearzone_graph.cli.kit import Parser

    p = Parser(prog=prog, description=__doc__.split("\n\n")[0])
    p.add_argument("name")
    p.add_argument("--form", choices=["quick", "full"], default="full")
    p.add_argument("--store", default="out/validation/validation.sqlite")
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--src", default=str(DOCS_DATA))
    p.add_argument("--out", default=None, help="default: --src (the files are replaced)")
    a = p.parse_args(argv)
    if a.name not in REGISTRY:
        p.error(f"unknown entry {a.name!r}; see 'python -m validation list'")
    Path(a.store).parent.mkdir(parents=True, exist_ok=True)
    with ResultStore(Path(a.store)) as st:
        rec = extend(a.name, a.form, st, Path(a.src), Path(a.out) if a.out else None, a.jobs)
    for c in rec["claims"]:
        print(f"{c['verdict']:11s} {c['claim']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
