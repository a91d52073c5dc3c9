"""List and run validation entries.

    python -m validation list
    python -m validation run [NAME ...] [--form quick|full] [--out DIR] [--jobs N]

(``shearzone validate ...`` runs this in the checkout.) Each entry writes
NAME.png, NAME.csv and NAME.json into --out/FORM; every finished run goes into
the SQLite store --out/validation.sqlite (one transaction each), so an
interrupted run resumes and a rerun computes nothing. The output folder is
checked before anything runs; a bad value gets one line and exit status 2.
"""

import json
import sys
import time

from shearzone_graph.cli.kit import (InputError, Parser, guarded, int_at_least, tool_prog,
                                 writable_folder)


def build_parser(prog: str | None = None) -> Parser:
    """The parser of ``python -m validation`` (``shearzone validate``)."""
    import argparse

    p = Parser(prog=prog or tool_prog("python -m validation"), description=__doc__,
               formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True, metavar="{list,run}",
                           parser_class=Parser)
    sub.add_parser("list", help="list the entries")
    r = sub.add_parser("run", help="run entries (all if none named)")
    r.add_argument("names", nargs="*", metavar="NAME", help="entries to run (default: all)")
    r.add_argument("--form", choices=["quick", "full"], default="quick",
                   help="quick: small lattices, minutes; full: the paper's sizes, hours")
    r.add_argument("--out", default="out/validation", metavar="DIR",
                   help="output folder (default out/validation)")
    r.add_argument("--jobs", type=int_at_least(1), default=2, metavar="N",
                   help="worker processes (default 2)")
    return p


def _run(a, prog: str) -> int:
    from shearzone_graph.store import ResultStore

    from . import entries  # noqa: F401  (registers the entries)
    from .common import REGISTRY, run_entry

    if a.cmd == "list":
        for name, e in REGISTRY.items():
            print(f"{name:22s} {e.title}")
        return 0
    names = a.names or list(REGISTRY)
    unknown = [n for n in names if n not in REGISTRY]
    if unknown:
        raise InputError(f"unknown entry {unknown[0]!r}; see '{prog} list'")
    root = writable_folder(a.out, "--out")
    if ResultStore.exists(root / "validation.sqlite"):   # a damaged store: refused, nothing made
        ResultStore(root / "validation.sqlite", create=False, readonly=True).close()
    out = writable_folder(root / a.form, "--out")
    summary = []
    with ResultStore(root / "validation.sqlite") as store:
        for i, n in enumerate(names, 1):
            t0 = time.time()
            print(f"{n} ({a.form}, entry {i} of {len(names)})", flush=True)
            rec = run_entry(REGISTRY[n], a.form, out, a.jobs, store,
                            log=lambda s: print(s, flush=True))
            for c in rec["claims"]:
                ours = c["ours"]
                err = c["ours_err"]
                es = f" +- {err:.3g}" if isinstance(err, float) else ""
                print(f"  {c['verdict']:18s} {c['claim']}: paper {c['paper']}, ours "
                      f"{ours:.4g}{es}" if isinstance(ours, float)
                      else f"  {c['verdict']} {c['claim']}")
            print(f"  {time.time() - t0:.1f} s", flush=True)
            summary.append(rec)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return 0


def main(argv=None) -> int:
    """Run ``python -m validation ARGV``; returns the exit status."""
    parser = build_parser()
    prog = parser.prog

    def work() -> int:
        try:
            a = parser.parse_args(argv)
        except SystemExit as exc:  # --help, or a usage error (one line, status 2)
            return int(exc.code or 0)
        return _run(a, prog)

    return guarded(prog, work)


if __name__ == "__main__":
    sys.exit(main())
