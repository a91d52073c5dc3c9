"""Regrade entries from their committed data, without running a band.

    python -m validation.regrade NAME [NAME ...] --form full [--src DIR] [--out DIR]

Each entry's ``analyse`` works from the table that it writes as ``NAME.csv``;
this command reads that CSV (from ``--src``, by default the committed
``docs/figures/validation``), grades every claim again under the current rules,
and writes ``NAME.json``, ``NAME.csv`` and ``NAME.png`` into ``--out``. The JSON
keeps the run record (points, bands, compute time, version) of the JSON it
replaces and says that it was regraded. ``tests/integration/test_validation.py`` uses the same
function to check that the committed claims are what the committed data give.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import pandas as pd

from .common import REGISTRY, ROOT_SEED
from . import entries  # noqa: F401  (registers the entries)
from .schema import read_record
from .schema import read_table as read_checked

DOCS_DATA = Path(__file__).resolve().parents[1] / "docs" / "figures" / "validation"


def read_table(src: Path, name: str) -> pd.DataFrame:
    """The committed table of entry ``name`` (status columns stay strings)."""
    return read_checked(Path(src) / f"{name}.csv", keep_default_na=True)


def regrade(name: str, form: str, src: Path = DOCS_DATA, out: Path | None = None) -> dict:
    """Claims of ``name`` recomputed from ``src/name.csv``; written to ``out`` if given."""
    e = REGISTRY[name]
    table = read_table(src, name)
    # without ``out`` the claims alone: no figure is drawn, nothing committed is touched
    target = None if out is None else Path(out)
    claims, csv_df, params = e.analyse(form, table, None, target)
    old = Path(src) / f"{name}.json"
    rec = read_record(old) if old.exists() else {
        "entry": name, "title": e.title, "caption": e.caption, "form": form,
        "points": int(len(csv_df)), "runs": int(len(csv_df)),
        "bands_total": int(csv_df["bands"].sum()) if "bands" in csv_df else 0,
        "compute_s": float("nan"), "version": "unrecorded", "root_seed": ROOT_SEED}
    rec.update({"parameters": params, "claims": [c.to_dict() for c in claims],
                "regraded_from": f"{name}.csv"})
    if out is not None:
        write_entry(target, name, csv_df, rec)
    return rec


def write_entry(folder: Path, name: str, table: pd.DataFrame, record: dict) -> None:
    """Write an entry's committed pair: ``NAME.csv`` (its table) and ``NAME.json`` (its record)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    table.to_csv(folder / f"{name}.csv", index=False)
    (folder / f"{name}.json").write_text(json.dumps(record, indent=2, default=float))


def main(argv=None) -> int:
    """Run ``python -m validation.regrade ARGV`` (a damaged table: one line naming it, and 2)."""
    from shearzone_graph.cli.kit import guarded

    return guarded("python -m validation.regrade", lambda: _main(argv))


def _main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m validation.regrade",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("names", nargs="+")
    p.add_argument("--form", choices=["quick", "full"], default="full")
    p.add_argument("--src", default=str(DOCS_DATA))
    p.add_argument("--out", default=None, help="default: --src (the files are replaced)")
    a = p.parse_args(argv)
    bad = [n for n in a.names if n not in REGISTRY]
    if bad:
        p.error(f"unknown entry {bad[0]!r}; see 'python -m validation list'")
    for n in a.names:
        rec = regrade(n, a.form, Path(a.src), Path(a.out or a.src))
        for c in rec["claims"]:
            print(f"{c['verdict']:11s} {c['claim']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
