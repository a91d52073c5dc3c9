"""List and run validation entries.

    python -m validation list
    python -m validation run [NAME ...] [--form quick|full] [--out DIR] [--jobs N]

Each entry writes NAME.png, NAME.csv and NAME.json into --out/FORM; every
finished run goes into the SQLite store --out/validation.sqlite (one
transaction each), so an interrupted run resumes and a rerun computes nothing.
"""

import argparse
import json
import sys
import time
from pathlib import Path

from shearzone_graph.store import ResultStore

from .common import REGISTRY, run_entry
from . import entries  # noqa: F401  (registers the entries)


def main(argv=None):
    p = argparse.ArgumentParser(prog="python -m validation", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="list the entries")
    r = sub.add_parser("run", help="run entries (all if none named)")
    r.add_argument("names", nargs="*")
    r.add_argument("--form", choices=["quick", "full"], default="quick")
    r.add_argument("--out", default="out/validation")
    r.add_argument("--jobs", type=int, default=2)
    a = p.parse_args(argv)
    if a.cmd == "list":
        for name, e in REGISTRY.items():
            print(f"{name:22s} {e.title}")
        return 0
    names = a.names or list(REGISTRY)
    unknown = [n for n in names if n not in REGISTRY]
    if unknown:
        print(f"error: unknown entry {unknown[0]!r}; see 'python -m validation list'", file=sys.stderr)
        return 2
    out = Path(a.out) / a.form
    Path(a.out).mkdir(parents=True, exist_ok=True)
    store = ResultStore(Path(a.out) / "validation.sqlite")
    summary = []
    for n in names:
        t0 = time.time()
        print(f"{n} ({a.form})", flush=True)
        rec = run_entry(REGISTRY[n], a.form, out, a.jobs, store,
                        log=lambda s: print(s, flush=True))
        for c in rec["claims"]:
            ours = c["ours"]
            err = c["ours_err"]
            es = f" +- {err:.3g}" if isinstance(err, float) else ""
            print(f"  {c['verdict']:18s} {c['claim']}: paper {c['paper']}, ours "
                  f"{ours:.4g}{es}" if isinstance(ours, float) else f"  {c['verdict']} {c['claim']}")
        print(f"  {time.time() - t0:.1f} s", flush=True)
        summary.append(rec)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
