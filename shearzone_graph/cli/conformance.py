"""``shearzone conformance export|check``: the corpus for engines written elsewhere."""

from __future__ import annotations

import argparse
import math
import os
import tempfile
from pathlib import Path

from .kit import InputError, check_names, show_progress, writable_folder

__all__ = ["add_conformance", "cmd_conformance"]


def _own_files(target: Path) -> set | None:
    """What a corpus export wrote into ``target``, as its corpus.json names it (relative
    paths, folders included); None if ``target`` holds no corpus.json that reads."""
    import json

    from .._conformance_corpus import corpus_files

    index = target / "corpus.json"
    try:
        if index.is_symlink() or not index.is_file() or index.stat().st_size > 16 << 20:
            return None
        doc = json.loads(index.read_bytes().decode("utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or "cases" not in doc:
        return None
    files = set(corpus_files(doc))
    return files | {f.split("/")[0] for f in files if "/" in f}


def _foreign(target: Path, own: set) -> list[str]:
    """Everything in ``target`` (relative paths) that is not in ``own``."""
    out = []
    for dirpath, dirnames, filenames in os.walk(target):
        rel = Path(dirpath).relative_to(target)
        for n in sorted(dirnames + filenames):
            r = (rel / n).as_posix()
            if r not in own or (target / r).is_symlink():
                out.append(r)
        dirnames[:] = [d for d in dirnames if (rel / d).as_posix() in own
                       and not (Path(dirpath) / d).is_symlink()]
    return out


def _remove_own(folder: Path, own: set) -> list[str]:
    """Remove the files of ``own`` from ``folder``, then the folders this empties; what is
    left (a file the export did not write) stays, and is returned."""
    for rel in sorted(own, key=lambda r: -r.count("/")):
        p = folder / rel
        try:
            if p.is_symlink() or p.is_file():
                p.unlink()
            elif p.is_dir() and not any(p.iterdir()):
                p.rmdir()
        except OSError:
            pass
    try:
        folder.rmdir()
        return []
    except OSError:
        return [str(p) for p in folder.rglob("*")]


def _export_conformance(args) -> int:
    """The corpus into a fresh folder beside ``FOLDER``, renamed into place when complete.

    FOLDER may be new, empty, or a corpus this command wrote before: then every file in it
    must be one that corpus's corpus.json names (its index and its cases' files); anything
    else in it (a file of the user's) refuses the export, and nothing is changed. Only the
    files the old corpus names are removed, never a folder as a whole.
    """
    import shutil

    from ..conformance import export_corpus

    target = Path(args.folder)
    check_names(target, "FOLDER")
    own = None
    if target.is_symlink():
        raise InputError(f"FOLDER: {str(target)!r} is a symbolic link; give the folder it "
                         "names, or a new one")
    if target.exists():
        if not target.is_dir():
            raise InputError(f"FOLDER: {str(target)!r} exists and is not a folder")
        if any(target.iterdir()):
            own = _own_files(target)
            if own is None:
                raise InputError(f"FOLDER: {str(target)!r} is not empty and holds no corpus; "
                                 "give a new or empty folder (a corpus this command wrote is "
                                 "replaced)")
            foreign = _foreign(target, own)
            if foreign:
                more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
                raise InputError(f"FOLDER: {str(target)!r} holds {foreign[0]!r}{more}, which "
                                 "the corpus export did not write; nothing is changed: give a "
                                 "new or empty folder, or move them away")
    parent = writable_folder(target.parent if str(target.parent) else Path("."), "FOLDER")
    work = Path(tempfile.mkdtemp(prefix=f".{target.name[:40]}.", suffix=".part", dir=parent))
    old = None
    try:
        n = export_corpus(work, quick=args.quick, progress=show_progress(args))
        if own is not None:
            old = Path(tempfile.mkdtemp(prefix=f".{target.name[:40]}.", suffix=".old",
                                        dir=parent))
            target.rename(old / "corpus")
        work.rename(target)
    except BaseException:   # nothing half-written: the partial corpus (ours) goes
        if old is not None and (old / "corpus").is_dir() and not target.exists():
            (old / "corpus").rename(target)     # the old corpus back where it was
            old.rmdir()
        shutil.rmtree(work, ignore_errors=True)
        raise
    left = []
    if old is not None:
        left = _remove_own(old / "corpus", own)
        if not left:
            old.rmdir()
    if args.verbosity >= 0:
        print(f"wrote {n} cases to {target}")
        if left:
            print(f"note: the old corpus is kept in {old / 'corpus'}: it gained files while "
                  "the new one was written")
    return 0


def _check_conformance(args) -> int:
    import shlex
    import shutil

    from .. import conformance

    folder = Path(args.folder)
    check_names(folder, "FOLDER")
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
