"""``shearzone conformance export|check``: the corpus for engines written elsewhere."""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

from .kit import InputError, show_progress, writable_folder

__all__ = ["add_conformance", "cmd_conformance"]


def _export_conformance(args) -> int:
    """The corpus into a fresh folder beside ``FOLDER``, renamed into place when complete."""
    import shutil

    from ..conformance import export_corpus

    target = Path(args.folder)
    if target.exists():
        if not target.is_dir():
            raise InputError(f"FOLDER: {str(target)!r} exists and is not a folder")
        if any(target.iterdir()) and not (target / "corpus.json").is_file():
            raise InputError(f"FOLDER: {str(target)!r} is not empty and holds no corpus; "
                             "give a new or empty folder (an existing corpus is replaced)")
    parent = writable_folder(target.parent if str(target.parent) else Path("."), "FOLDER")
    work = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".part", dir=parent))
    try:
        n = export_corpus(work, quick=args.quick, progress=show_progress(args))
        old = None
        if target.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".old", dir=parent))
            target.rename(old / "corpus")
        work.rename(target)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:   # nothing half-written: the partial corpus goes
        shutil.rmtree(work, ignore_errors=True)
        raise
    if args.verbosity >= 0:
        print(f"wrote {n} cases to {target}")
    return 0


def _check_conformance(args) -> int:
    import shlex
    import shutil

    from .. import conformance

    folder = Path(args.folder)
    if not folder.is_dir():
        raise InputError(f"FOLDER: {str(folder)!r} is not a folder (write one with "
                         "'shearzone conformance export FOLDER')")
    if not (folder / "corpus.json").is_file():
        raise InputError(f"FOLDER: {str(folder)!r} holds no corpus.json (write one with "
                         "'shearzone conformance export FOLDER')")
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        raise InputError(f"--timeout must be a number of seconds > 0, got {args.timeout:g}")
    if args.engine is not None:
        from ..engines import get_engine

        try:    # a name that is not an engine, or a plugin that does not load: one line
            get_engine(args.engine)
        except ValueError as exc:
            raise InputError(f"--engine: {exc}") from None
        return _run_check(args, conformance)
    try:
        argv = shlex.split(args.command)
    except ValueError as exc:
        raise InputError(f"--command {args.command!r}: {exc}") from None
    if not argv:
        raise InputError("--command is empty")
    if shutil.which(argv[0]) is None:
        raise InputError(f"--command: {argv[0]!r} is not an executable program "
                         "(give a path or a command on PATH)")
    return _run_check(args, conformance)


def _run_check(args, conformance) -> int:
    try:
        return conformance.run(args)
    except ValueError as exc:   # a corpus this version cannot read
        raise InputError(f"FOLDER: {exc}") from None


def cmd_conformance(args) -> int:
    """``shearzone conformance export|check``: the corpus for engines written elsewhere."""
    if args.conformance_command == "export":
        return _export_conformance(args)
    return _check_conformance(args)


def add_conformance(sub, common) -> None:
    from ..conformance import add_arguments

    c = sub.add_parser("conformance", parents=[common],
                       help="a corpus of cases for engines in other languages, and its checker",
                       description="export FOLDER writes the oracle's bands for every variant "
                                   "and extreme; check FOLDER --command CMD runs CMD CASE_DIR "
                                   "on each case and compares its band (docs/conformance.md).")
    add_arguments(c)
    # -v/-q after the action too (`conformance export DIR -q`), on top of the shared ones
    for action in c._subparsers._group_actions:
        for p in action.choices.values():
            g = p.add_argument_group("messages")
            g.add_argument("-v", "--verbose", action="count", default=argparse.SUPPRESS,
                           help="more messages (-vv for debugging)")
            g.add_argument("-q", "--quiet", action="count", default=argparse.SUPPRESS,
                           help="only errors; no summary, no progress bar")
    c.set_defaults(func=cmd_conformance)
