"""The command-line kit: the parser, argument types, writable-path checks and :func:`guarded`.

Every ``shearzone`` subcommand is built with it, and so are the tools that live
outside the package (``validation/``, ``benchmarks/``): they build their parsers
with :class:`Parser` and :func:`tool_prog`, and run their ``main`` through
:func:`guarded`, so they report errors and interrupts the same way when
``shearzone validate``/``shearzone bench`` runs them. This module is the only part
of :mod:`shearzone_graph.cli` they import.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import signal
import stat
import sys
import tempfile
from pathlib import Path
from typing import Callable, Sequence

from . import _exit
from ._exit import READY_ENV
from .._signals import interrupt_behind

__all__ = ["InputError", "Parser", "tool_prog", "guarded", "int_at_least", "float_between",
           "writable_folder", "writable_file", "readable_file", "distinct_paths", "same_file",
           "check_names", "json_document_with", "csv_table_with", "file_kind", "FILE_KINDS",
           "PROG_ENV",
           "READY_ENV", "user_errors", "setup_logging", "show_progress"]

#: Environment variable giving a tool run by ``shearzone validate``/``bench`` its program name.
PROG_ENV = "SHEARZONE_PROG"


class InputError(ValueError):
    """Bad input found by the CLI itself (an output path, a flag combination)."""


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line with exit status 2."""

    def error(self, message):  # one line, exit status 2, no usage block
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def tool_prog(default: str) -> str:
    """The program name for a tool's parser: ``$SHEARZONE_PROG`` if set, else ``default``.

    ``shearzone validate`` sets it to ``"shearzone validate"`` when it runs
    ``python -m validation``, so usage lines say what the user typed.
    """
    from ..environment import BadEnvironment, value

    try:
        return value(PROG_ENV) or default
    except BadEnvironment:   # guarded() refuses it in one line; the parser is built first
        return default


# --- argument types: a bad value is a one-line usage error naming the flag ----------------
def int_at_least(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type=``: an integer in ``[lo, hi]`` (``hi`` None: no upper limit).

    Examples
    --------
    >>> int_at_least(1)("3")
    3
    """
    def conv(text: str) -> int:
        try:
            v = int(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            want = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
            raise argparse.ArgumentTypeError(f"must be {want}, got {v}")
        return v

    conv.__name__ = "integer"
    return conv


def float_between(lo: float, hi: float) -> Callable[[str], float]:
    """An argparse ``type=``: a finite number in ``[lo, hi]``.

    Examples
    --------
    >>> float_between(0, 1)("0.5")
    0.5
    """
    def conv(text: str) -> float:
        try:
            v = float(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
        if not math.isfinite(v) or not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"must be in [{lo:g}, {hi:g}], got {text}")
        return v

    conv.__name__ = "number"
    return conv


# --- helpers ------------------------------------------------------------------------------
def setup_logging(level: int) -> None:
    """Log to stderr at the level of ``-v``/``-q`` (their count, ``verbose - quiet``)."""
    levels = {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}
    logging.basicConfig(level=levels.get(max(-1, min(level, 2)), logging.DEBUG),
                        format="shearzone: %(message)s", stream=sys.stderr, force=True)


def show_progress(args) -> bool:
    """Whether a command shows a progress bar: stderr is a terminal and not ``-q``."""
    return sys.stderr.isatty() and args.verbosity >= 0


def writable_folder(path, flag: str, create: bool = True) -> Path:
    """Make sure ``path`` is (or can become) a writable folder, or raise naming ``flag``.

    Parameters
    ----------
    path : str or Path
    flag : str
        The option the path came from, named in the error.
    create : bool
        Create a missing folder (and its parents); else a missing folder is an error.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        The path is a file, cannot be created, or is not writable.
    """
    p = Path(path)
    check_names(p, flag)
    if _stat(p, flag) is not None and not p.is_dir():
        raise InputError(f"{flag}: {str(p)!r} exists and is not a folder")
    if not p.exists():
        if not create:
            raise InputError(f"{flag}: folder {str(p)!r} does not exist")
        try:
            p.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{flag}: cannot create folder {str(p)!r}: "
                             f"{exc.strerror or exc}") from None
    try:
        with tempfile.TemporaryFile(dir=p):
            pass
    except OSError as exc:
        raise InputError(f"{flag}: folder {str(p)!r} is not writable: "
                         f"{exc.strerror or exc}") from None
    return p


#: What :func:`file_kind` calls each kind of file, for messages.
FILE_KINDS = {"empty": "an empty file", "sqlite": "an SQLite database (a result store?)",
              "zip": "a zip or .npz archive (a checkpoint?)", "png": "a PNG image",
              "parquet": "a Parquet table", "json": "a JSON document", "text": "a text file",
              "binary": "a binary file"}


def file_kind(path) -> str:
    """What an existing regular file is, from its first bytes: a key of :data:`FILE_KINDS`."""
    with open(path, "rb") as fh:
        head = fh.read(4096)
    if not head:
        return "empty"
    for magic, kind in ((b"SQLite format 3\x00", "sqlite"), (b"PK\x03\x04", "zip"),
                        (b"\x89PNG\r\n\x1a\n", "png"), (b"PAR1", "parquet")):
        if head.startswith(magic):
            return kind
    try:
        text = head.decode("utf-8")
    except UnicodeDecodeError as exc:
        if exc.start < len(head) - 4:      # not merely a character cut at the 4096th byte
            return "binary"
        text = head[:exc.start].decode("utf-8")
    if "\x00" in text:
        return "binary"
    if not text.lstrip().startswith(("{", "[")):
        return "text"
    if len(head) < 4096:   # the whole file: a TOML table header `[scene]` is not JSON
        import json

        try:
            json.loads(text)
        except ValueError:
            return "text"
    return "json"


def _name_max(p: Path) -> int:
    """The longest file name (bytes) the file system under ``p`` allows (255 if unknown)."""
    q = Path(os.path.abspath(p))
    for d in (q, *q.parents):
        try:
            return int(os.pathconf(d, "PC_NAME_MAX"))
        except (OSError, ValueError):
            continue
    return 255   # pragma: no cover - even / has no answer


def check_names(path, flag: str) -> None:
    """Refuse a path with a name longer than its file system allows, before anything is done.

    Raises
    ------
    InputError
        Naming ``flag``, the name's length and the limit.
    """
    p = Path(path)
    limit = _name_max(p.parent if str(p.parent) else Path("."))
    for part in p.parts:
        n = len(os.fsencode(part))
        if n > limit:
            shown = part if len(part) <= 40 else f"{part[:20]}...{part[-10:]}"
            raise InputError(f"{flag}: the name {shown!r} in {_short(p)!r} is {n} bytes long, "
                             f"more than the {limit} this file system allows; give a shorter "
                             "path")


def _short(p) -> str:
    text = str(p)
    return text if len(text) <= 120 else f"{text[:60]}...{text[-40:]}"


def _stat(p: Path, flag: str, follow: bool = True):
    """``os.stat`` (``os.lstat`` unless ``follow``) of ``p``, None if it does not exist."""
    try:
        return p.stat() if follow else p.lstat()
    except (FileNotFoundError, NotADirectoryError):
        return None
    except OSError as exc:
        raise InputError(f"{flag}: cannot read {_short(p)!r}: {exc.strerror or exc}") from None


def readable_file(path, flag: str, what: str = "file") -> Path:
    """Make sure ``path`` is an existing regular file this process may read, or raise.

    Parameters
    ----------
    path : str or Path
    flag : str
        The argument the path came from, named in the error.
    what : str
        What the file should be, for the message (``"store"``).

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Missing, a folder, a device, or unreadable: one line, and nothing is written.
    """
    p = Path(path)
    check_names(p, flag)
    st = _stat(p, flag)
    if st is None:
        raise InputError(f"{flag}: {what} {_short(p)!r} does not exist")
    if not stat.S_ISREG(st.st_mode):
        kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise InputError(f"{flag}: {what} {_short(p)!r} is {kind}")
    if not os.access(p, os.R_OK):
        raise InputError(f"{flag}: cannot read {what} {_short(p)!r}: permission denied")
    return p


def _file_key(p, folders: dict | None = None) -> tuple:
    """What :func:`same_file` compares: the inode of an existing file, else the absolute path
    with every link resolved (``folders``: resolved folders already seen, to reuse)."""
    try:
        st = os.stat(p)
        return ("inode", st.st_dev, st.st_ino)
    except (OSError, ValueError):
        pass
    a = os.path.abspath(p)
    if os.path.lexists(a):    # a link to nothing: where it points
        return ("path", os.path.realpath(a))
    head, name = os.path.split(a)
    if folders is None:
        folders = {}
    if head not in folders:
        folders[head] = os.path.realpath(head)
    return ("path", os.path.join(folders[head], name))


def same_file(a, b) -> bool:
    """Whether paths ``a`` and ``b`` name one file: the same inode when both exist (hard
    links, symbolic links), else the same absolute path with every link resolved."""
    a, b = Path(a), Path(b)
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return os.path.realpath(os.path.abspath(a)) == os.path.realpath(os.path.abspath(b))


def distinct_paths(reads: dict | None = None, writes: dict | None = None,
                   updates: dict | None = None) -> None:
    """The one check of a command's paths: no output is a file the command reads, nor another
    output. Every command calls it once, with all its paths, before anything is done.

    Parameters
    ----------
    reads : dict, optional
        ``{description: path}`` of the files the command only reads (``"the --config"``).
    writes : dict, optional
        ``{description: path}`` of the files it writes (``"--json"``); the first named of a
        colliding pair is the one the message starts with, so flags go first.
    updates : dict, optional
        ``{description: path}`` of files it reads and writes on purpose (a checkpoint, a
        store): each may be itself, but no other input or output.

    ``None`` paths are left out. Paths are compared by :func:`same_file`.

    Raises
    ------
    InputError
        ``DESCRIPTION: 'PATH' is also OTHER; give another path``.
    """
    reads = [(k, v) for k, v in (reads or {}).items() if v is not None]
    outs = [(k, v) for d in (writes, updates) for k, v in (d or {}).items() if v is not None]
    # a message starts with the flag of a pair where it can (``--json``, not ``the run's
    # result.json (--out)``): flags first
    outs.sort(key=lambda kv: not str(kv[0]).startswith("-"))
    # one key per path (its inode, else its resolved path): linear in the number of paths;
    # the outputs come first, so a pair whose first member is a read is two reads (allowed)
    first, folders = {}, {}
    for i, (what, p) in enumerate([*outs, *reads]):
        k = _file_key(p, folders)
        if k not in first:
            first[k] = (i, what, p)
            continue
        j, other, q = first[k]
        if j < len(outs):
            raise InputError(f"{other}: {_short(q)!r} is also {what}; give another path")


def json_document_with(*keys: str, limit: int = 64 << 20) -> Callable[[Path], bool]:
    """A predicate for :func:`writable_file`'s ``ours``: the file is one strict JSON object
    (at most ``limit`` bytes) holding every one of ``keys``."""
    import json

    def ours(p: Path) -> bool:
        try:
            if p.stat().st_size > limit:
                return False
            d = json.loads(p.read_bytes().decode("utf-8"))
        except (OSError, ValueError):
            return False
        return isinstance(d, dict) and all(k in d for k in keys)

    return ours


def csv_table_with(*columns: str) -> Callable[[Path], bool]:
    """A predicate for :func:`writable_file`'s ``ours``: a UTF-8 CSV table whose header
    names every one of ``columns``."""
    import csv

    def ours(p: Path) -> bool:
        try:
            with open(p, encoding="utf-8", newline="") as fh:
                header = next(csv.reader([fh.readline(1 << 20)]), [])
        except (OSError, ValueError, csv.Error):
            return False
        return set(columns) <= set(header)

    return ours


def writable_file(path, flag: str, suffixes: Sequence[str] | None = None,
                  replaces: Sequence[str] | None = None,
                  others: dict | None = None, ours: tuple | None = None) -> Path:
    """Make sure a file can be written at ``path`` (its folder is created if missing).

    Parameters
    ----------
    path : str or Path
        A file name: a path ending in ``/`` names a folder and is refused. A symbolic
        link is written through (:func:`~shearzone_graph.persist.write_target`: its target
        is replaced, or made with its folder if it does not exist; the link stays).
    flag : str
        The option the path came from, named in the error.
    suffixes : sequence of str, optional
        Accepted file name endings (``".csv"``); anything else is refused.
    replaces : sequence of str, optional
        The kinds of existing file (:func:`file_kind`) the command may write over, e.g.
        ``("json",)``; an existing file of another kind is refused and left as it is.
        ``None``: any regular file.
    others : dict, optional
        ``{description: path}`` of the command's other inputs and outputs; ``path`` may be
        none of them (:func:`distinct_paths` checks every path of a command at once).
    ours : (str, callable), optional
        ``(description, predicate)``: an existing, non-empty file is written over only if
        ``predicate(path)`` holds (a file this command wrote before, e.g.
        :func:`json_document_with`); any other is refused, named as not ``description``,
        and left as it is.

    Returns
    -------
    Path

    Raises
    ------
    InputError
    """
    text = os.fspath(path)
    p = Path(path)
    if text.endswith(("/", os.sep)):
        raise InputError(f"{flag}: {_short(text)!r} ends with '/', so it names a folder; "
                         "give a file name")
    check_names(p, flag)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise InputError(f"{flag}: cannot write {p.suffix or 'a file without a suffix'!s} "
                         f"({_short(p)!r}); use {' or '.join(suffixes)}")
    lst = _stat(p, flag, follow=False)
    st = _stat(p, flag) if lst is not None else None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise InputError(f"{flag}: {_short(p)!r} is a folder, not a file")
    if st is not None and not stat.S_ISREG(st.st_mode):
        # a device or a fifo: the atomic rename would replace the node itself (/dev/null)
        raise InputError(f"{flag}: {_short(p)!r} is not a regular file (a device or a pipe); "
                         "give a file name")
    distinct_paths(writes={flag: p, **(others or {})})
    if st is not None and (replaces is not None or ours is not None):
        try:
            kind = file_kind(p)
        except OSError as exc:
            raise InputError(f"{flag}: cannot read {_short(p)!r}: {exc.strerror or exc}") \
                from None
        if kind != "empty" and replaces is not None and kind not in replaces:
            want = " or ".join(FILE_KINDS[k].split(" (")[0] for k in replaces)
            raise InputError(f"{flag}: {_short(p)!r} exists and is {FILE_KINDS[kind]}, not "
                             f"{want}; it is left as it is: give another path")
        if kind != "empty" and ours is not None and not ours[1](p):
            raise InputError(f"{flag}: {_short(p)!r} exists and is {FILE_KINDS[kind]}, not "
                             f"{ours[0]}; it is left as it is: give another path")
    from ..persist import write_target

    # a symbolic link is written through (persist.write_target): its target's folder
    target = write_target(p)
    writable_folder(target.parent if str(target.parent) else Path("."), flag)
    return p


# --- running a command --------------------------------------------------------------------
def user_errors() -> tuple[type[BaseException], ...]:
    """Exception types that are the user's input, reported in one line with exit status 2."""
    from ..config import ConfigError
    from ..environment import BadEnvironment
    from ..sizing import LatticeTooLarge
    from ..store import StoreError
    from ..sweep import ExecutorError

    return (InputError, ConfigError, StoreError, ExecutorError, LatticeTooLarge, BadEnvironment)


def _started_as_a_tool() -> bool:
    """Whether this process is a tool that ``shearzone validate``/``bench`` started: it is
    then the command, and defers an interrupt inside an import (``main()`` of a tool called
    from Python, a test's, leaves the caller's Ctrl-C and imports alone)."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    return bool(os.environ.get(PROG_ENV)) and spec is not None and \
        spec.name.split(".")[0] in ("validation", "benchmarks")


def _interrupted(prog: str, exc: KeyboardInterrupt) -> int:
    """The one line of an interrupt, and its status (128 + the signal number)."""
    signum = getattr(exc, "signum", signal.SIGINT)
    _exit.record_interrupt(128 + int(signum))   # first: the process is on its way out
    what = "interrupted" if signum == signal.SIGINT else \
        f"stopped by {signal.Signals(signum).name}"
    note = getattr(exc, "shearzone_note", "")
    # say(): after SIGHUP the terminal may be gone, and a failed write must not hide the status
    _exit.say(f"{prog}: {what}" + (f"; {note}" if note else ""))
    return 128 + int(signum)


def guarded(prog: str, fn: Callable[[], int], errors: tuple = ()) -> int:
    """Run ``fn()`` as a command named ``prog``: its exit status, or one line on stderr.

    A user error (``InputError``, a configuration or store error, a bad environment
    variable (:func:`shearzone_graph.environment.check`, before ``fn``), or one of
    ``errors``) gives ``prog: error: MESSAGE`` and status 2; an interrupt
    (Ctrl-C, SIGTERM, SIGHUP) gives ``prog: interrupted`` (``prog: stopped by SIGTERM``)
    and 128 + the signal number; an engine that raises during a run
    (:class:`~shearzone_graph.engines.base.EngineFailure`) gives one line naming the engine
    and what it raised, and status 1; a closed pipe on stdout ends quietly with status 0.

    Parameters
    ----------
    prog : str
        Program name, as the user typed it (``"shearzone validate"``).
    fn : callable
        The command's work; returns the exit status.
    errors : tuple of exception types
        Further exception types to report as user errors.

    Returns
    -------
    int
    """
    try:
        # inside the try: a signal that lands while the handlers are (re)installed, just
        # after a caller's ready file appeared, still gets the one line
        _exit.install_signal_handlers(defer=_started_as_a_tool())
        from .. import environment

        environment.prepare()    # matplotlib's folder, when the home cannot be written
        environment.check()      # every variable read, before any work: one line if bad
        status = int(fn() or 0)
        if sys.stdout is not None:   # None: started with stdout closed (`>&-`)
            sys.stdout.flush()   # here, not at exit: a full disk or a closed stream gets its line
        return status
    except KeyboardInterrupt as exc:
        return _interrupted(prog, exc)
    except BrokenPipeError:  # `shearzone export s.sqlite | head`
        # Python flushes stdout at exit: point it at /dev/null so that flush is quiet too.
        _exit.stdout_to_devnull()
        return 0
    except OSError as exc:
        # a stream or a file that cannot be written (`> /dev/full`, a full disk): one line,
        # status 1; what was written before stays written
        stream = isinstance(exc, _exit.StreamError)
        where = "standard output" if stream else (f"{exc.filename!r}" if exc.filename
                                                   else "a file")
        _exit.say(f"{prog}: error: cannot write {where}: {exc.strerror or exc}")
        if stream:
            _exit.stdout_to_devnull()
        return 1
    except Exception as exc:
        interrupt = interrupt_behind(exc)
        if interrupt is not None:   # an interrupt that a compiled extension disguised
            return _interrupted(prog, interrupt)
        try:
            user = user_errors() + tuple(errors)
        except KeyboardInterrupt:
            raise
        if isinstance(exc, user):
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return 2
        from ..engines.base import EngineFailure

        if isinstance(exc, EngineFailure):   # the engine's failure, not the input's: status 1
            print(f"{prog}: error: {exc}", file=sys.stderr)
            return 1
        raise
