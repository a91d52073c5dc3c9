"""``shearzone export``: the result store as a CSV or Parquet table."""

from __future__ import annotations

import io
import sys
from pathlib import Path

from .kit import InputError, csv_table_with, distinct_paths, readable_file, writable_file
from .outputs import atomic_write

__all__ = ["EXPORT_FORMATS", "add_export", "cmd_export"]

#: The ``--out`` suffixes and the format each means.
EXPORT_FORMATS = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}
#: The columns every export has (one row a run, or a scene with --replicas): what makes an
#: existing table one that ``--out`` may write over.
_EXPORT_COLUMNS = ("split_radius", "fill_height", "disorder", "R_c", "R_c_err")


def _parquet_is_ours(p: Path) -> bool:
    try:
        import pyarrow.parquet as pq

        names = set(pq.read_schema(p).names)
    except Exception:   # not readable as Parquet (or no pyarrow): not ours to replace
        return False
    return set(_EXPORT_COLUMNS) <= names


_CSV_OURS = ("a table written by shearzone export (with the columns "
             f"{', '.join(_EXPORT_COLUMNS)})", csv_table_with(*_EXPORT_COLUMNS))
_PARQUET_OURS = ("a table written by shearzone export", _parquet_is_ours)


def cmd_export(args) -> int:
    """``shearzone export STORE``: the table on stdout or into ``--out``."""
    from ..store import ResultStore

    store_path = readable_file(args.store, "STORE", "store")
    distinct_paths(reads={"the store being exported": store_path}, writes={"--out": args.out})
    fmt = args.format
    out = None
    if args.out:
        suffix = Path(args.out).suffix.lower()
        if fmt is None:
            if suffix not in EXPORT_FORMATS:
                raise InputError(f"--out: cannot export to {suffix or 'a file without a suffix'}"
                                 f" ({args.out!r}); use .csv or .parquet")
            fmt = EXPORT_FORMATS[suffix]
        out = writable_file(args.out, "--out",
                            replaces=("parquet",) if fmt == "parquet" else ("text",),
                            ours=_PARQUET_OURS if fmt == "parquet" else _CSV_OURS)
    fmt = fmt or "csv"
    if fmt == "parquet":
        if out is None:
            raise InputError("--format parquet needs --out PATH")
        try:
            import pyarrow  # noqa: F401
        except ImportError:
            raise InputError("--format parquet needs pyarrow (pip install pyarrow); "
                             "use --format csv") from None
    with ResultStore(store_path, create=False, readonly=True) as st:
        df = st.replica_table() if args.replicas else st.table()
    if out is None:
        df.to_csv(sys.stdout, index=False)
        return 0
    buf = io.BytesIO()
    if fmt == "parquet":
        df.to_parquet(buf, index=False)
    else:
        buf.write(df.to_csv(index=False).encode())
    atomic_write(out, buf.getvalue())
    if args.verbosity >= 0:
        what = (f"{len(df)} scenes ({int(df['replicas'].sum())} runs)" if args.replicas
                else f"{len(df)} runs")
        print(f"wrote {what} x {len(df.columns)} columns to {out} ({fmt})")
    return 0


def add_export(sub, common) -> None:
    e = sub.add_parser("export", parents=[common], help="the store as a CSV or Parquet table",
                       description="One row per stored run: scene, inputs, numbers. A run's "
                       "X_err is its own block-jackknife error, which can understate the "
                       "scatter of a run too short to bound it (docs/accuracy.md); "
                       "--replicas combines each scene's replicas instead.")
    e.add_argument("store", metavar="STORE", help="SQLite store")
    e.add_argument("--out", "-o", metavar="PATH",
                   help="file to write, .csv or .parquet (default: CSV on stdout)")
    e.add_argument("--format", metavar="{csv,parquet}", choices=("csv", "parquet"),
                   help="default: from the --out suffix (.csv, .parquet/.pq)")
    e.add_argument("--replicas", action="store_true",
                   help="one row per scene (and run length, engine): the mean over its "
                   "replicas, X_err their spread, the calibrated error bar (a sweep grid's "
                   "replicas = N; nan with fewer than 2)")
    e.set_defaults(func=cmd_export)
