"""Every environment variable the package reads, each with its parser, and the one check of them.

The package reads its own variables (:data:`VARIABLES`: the memory limit, the scheduler's
time-out, the engine under test, the names and files that ``shearzone validate`` hands its
tools), and depends on the variables of two libraries it imports: matplotlib's ``MPLBACKEND``
and ``MPLCONFIGDIR``, and numba's ``NUMBA_*`` switches. Each is read through :func:`value`,
and :func:`check` (which every command calls before any work, in
:func:`~shearzone_graph.cli.kit.guarded`) reads them all: a bad value is refused in one line
naming the variable and the value (:class:`BadEnvironment`, exit status 2), never a
traceback after the work.

* ``MPLBACKEND`` must be a backend matplotlib knows (the package draws with the Agg canvas
  whatever the backend; a bad name would stop matplotlib's import, after the run).
* ``MPLCONFIGDIR``: when matplotlib's configuration or cache folder cannot be written (a
  read-only home), :func:`prepare` points it at a private folder under the temporary
  directory, quietly (matplotlib would warn twice, and build its font cache anew each time).
* ``NUMBA_*``: read by numba's own parser; a value it cannot read (or that stops its import,
  ``NUMBA_NUM_THREADS=0``) is refused. ``NUMBA_DISABLE_JIT=1`` (numba's debugging switch) is
  honoured: the package then runs without compiling (:func:`jit_disabled`).
"""

from __future__ import annotations

import math
import os
import re
import sys
from dataclasses import dataclass
from typing import Any, Callable

__all__ = ["BadEnvironment", "Variable", "VARIABLES", "value", "check", "prepare",
           "jit_disabled", "format_bytes", "shown"]


class BadEnvironment(ValueError):
    """An environment variable holds a value the package cannot use (one line)."""


def shown(raw: str, limit: int = 60) -> str:
    """``raw`` quoted for a one-line message: control characters escaped, long values cut."""
    return repr(raw) if len(raw) <= limit else repr(raw[:limit]) + "..."


# --- parsers: each takes the stripped text (never empty) and returns the value or raises
#     ValueError with what was expected -------------------------------------------------------
_UNITS = {"": 1, "b": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}
_SIZE = re.compile(r"(?P<num>[0-9]*\.?[0-9]+(?:e[+-]?[0-9]+)?)\s*(?P<unit>[kmgt]?)(?:i?b)?",
                   re.IGNORECASE)


def parse_size(text: str) -> int | None:
    """Bytes: a number with an optional ``K``, ``M``, ``G`` or ``T`` (powers of 1024; a bare
    number is bytes); ``off`` or ``none``: no limit (None)."""
    if text.lower() in ("off", "none"):
        return None
    m = _SIZE.fullmatch(text)
    want = ("a size: bytes, or a number with K, M, G or T (powers of 1024: 512M, 40G; a bare "
            "number is bytes), or 'off'")
    if m is None:
        raise ValueError(f"not {want}")
    v = float(m["num"]) * _UNITS[m["unit"].lower()]
    if not math.isfinite(v):
        raise ValueError(f"too large to be {want}")
    if v < 1:
        raise ValueError(f"less than one byte; give {want}")
    return int(v)


def parse_seconds(text: str) -> float:
    """Seconds: a finite number in ``(0, 86400]``."""
    try:
        if not text.isascii():
            raise ValueError
        v = float(text)
    except ValueError:
        raise ValueError("not a number of seconds (e.g. 20)") from None
    if not (math.isfinite(v) and 0 < v <= 86400):
        raise ValueError("must be a number of seconds in (0, 86400]")
    return v


def parse_line(text: str) -> str:
    """Printable text of at most 200 characters (it is printed in one-line messages)."""
    if len(text) > 200 or not text.isprintable():
        raise ValueError("must be printable text of at most 200 characters, on one line")
    return text


def parse_path(text: str) -> str:
    """Any path (an unusable one is handled where it is used)."""
    return text


def parse_engine(text: str) -> str:
    """The name of a registered engine."""
    from .engines.registry import registered

    names = registered()
    if text not in names:
        raise ValueError(f"not a registered engine; the registered ones: {', '.join(names)}")
    return text


#: matplotlib's built-in backend names (checked without importing matplotlib).
_BACKENDS = {"agg", "cairo", "pdf", "pgf", "ps", "svg", "template", "gtk3agg", "gtk3cairo",
             "gtk4agg", "gtk4cairo", "macosx", "nbagg", "notebook", "qtagg", "qtcairo",
             "qt5agg", "qt5cairo", "tkagg", "tkcairo", "webagg", "wx", "wxagg", "wxcairo",
             "inline"}


def parse_backend(text: str) -> str:
    """A matplotlib backend: a known name or ``module://...`` (else matplotlib is asked)."""
    if text.lower() in _BACKENDS or text.startswith("module://") and text.isprintable():
        return text
    saved = os.environ.pop("MPLBACKEND", None)   # matplotlib reads it at import and stops there
    try:
        from matplotlib import rcsetup
    except ImportError:
        return text     # no matplotlib: nothing reads it
    finally:
        if saved is not None:
            os.environ["MPLBACKEND"] = saved
    try:
        rcsetup.validate_backend(text)
    except (ValueError, TypeError):
        raise ValueError("not a matplotlib backend (Agg, PDF, SVG, ... or module://NAME); "
                         "unset it, or name one") from None
    return text


def parse_int(text: str) -> int:
    """An integer (numba reads its switches with ``int()``)."""
    try:
        return int(text)
    except ValueError:
        raise ValueError("not an integer (0 or 1)") from None


@dataclass(frozen=True)
class Variable:
    """One environment variable: its name, parser, default and what it is for."""

    name: str
    parse: Callable[[str], Any]
    default: Any
    what: str


#: Every variable the package reads (the numba switches beyond ``NUMBA_DISABLE_JIT`` are
#: checked by numba's own parser, in :func:`check`).
VARIABLES = {v.name: v for v in (
    Variable("SHEARZONE_MEMORY_LIMIT", parse_size, "machine",
             "bytes a run may need (512M, 40G, off); default this machine's memory"),
    Variable("SHEARZONE_SCHEDULER_TIMEOUT", parse_seconds, 20.0,
             "seconds to connect to a Dask scheduler (default 20)"),
    Variable("SHEARZONE_TEST_ENGINE", parse_engine, None,
             "the engine the package's tests compare with the oracle"),
    Variable("SHEARZONE_PROG", parse_line, None,
             "the program name a tool run by 'shearzone validate'/'bench' prints"),
    Variable("SHEARZONE_READY_FILE", parse_path, None,
             "a file the command creates once it answers signals in one line"),
    Variable("MPLBACKEND", parse_backend, None, "matplotlib's backend"),
    Variable("NUMBA_DISABLE_JIT", parse_int, 0,
             "numba's switch: 1 runs every kernel as plain Python"),
)}


def value(name: str):
    """The parsed value of the variable ``name`` (its default if unset or blank).

    Raises
    ------
    BadEnvironment
        The value cannot be parsed (one line naming the variable and the value).
    """
    var = VARIABLES[name]
    raw = os.environ.get(name)
    if raw is None or not raw.strip():
        return var.default
    try:
        return var.parse(raw.strip())
    except ValueError as exc:
        raise BadEnvironment(f"{name}={shown(raw)}: {exc}") from None


def jit_disabled() -> bool:
    """Whether ``NUMBA_DISABLE_JIT`` asks numba not to compile (numba reads it the same way)."""
    try:
        return bool(value("NUMBA_DISABLE_JIT"))
    except BadEnvironment:   # numba warns and compiles; check() refuses it before a command
        return False


def _numba_switches() -> None:
    """The ``NUMBA_*`` variables set here, read by numba's own parser: a value it cannot read
    (it warns and carries on) or one that stops its import is refused."""
    import importlib.util

    mine = sorted(k for k in os.environ if k.startswith("NUMBA_"))
    if not mine or "numba" in sys.modules or importlib.util.find_spec("numba") is None:
        return
    import warnings

    from ._signals import held

    with warnings.catch_warnings(record=True) as seen, held():
        warnings.simplefilter("always")
        try:
            import numba  # noqa: F401 - its import reads the switches
        except Exception as exc:  # noqa: BLE001 - numba refused its environment
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            named = ", ".join(f"{k}={shown(os.environ[k])}" for k in mine)
            raise BadEnvironment(f"numba cannot start with {named}: {first}") from None
    for w in seen:
        m = re.match(r"Environment variable '(\w+)' is defined but", str(w.message))
        if m and m[1] in os.environ:
            raise BadEnvironment(f"{m[1]}={shown(os.environ[m[1]])}: numba cannot read it "
                                 "(numba's switches are mostly integers: 0 or 1)")


def check() -> None:
    """Read every variable the package and its libraries use; raise on the first bad one.

    Raises
    ------
    BadEnvironment
    """
    for name in VARIABLES:
        value(name)
    _numba_switches()


# --- matplotlib's folder --------------------------------------------------------------------
def _writable(path: str) -> bool:
    """Whether ``path`` is a writable folder, or could be made one (its nearest existing
    ancestor is a writable folder); nothing is created."""
    p = os.path.abspath(path)
    while not os.path.lexists(p):
        parent = os.path.dirname(p)
        if parent == p:
            return False
        p = parent
    return os.path.isdir(p) and os.access(p, os.W_OK | os.X_OK)


def _matplotlib_dirs() -> list[str]:
    """The folders matplotlib writes to here (its configuration and its cache)."""
    given = os.environ.get("MPLCONFIGDIR")
    if given:
        return [given]
    home = os.path.expanduser("~")
    if sys.platform == "darwin":   # pragma: no cover - not tested on macOS
        return [os.path.join(home, ".matplotlib")]
    return [os.path.join(os.environ.get("XDG_CONFIG_HOME") or os.path.join(home, ".config"),
                         "matplotlib"),
            os.path.join(os.environ.get("XDG_CACHE_HOME") or os.path.join(home, ".cache"),
                         "matplotlib")]


def prepare() -> None:
    """Point ``MPLCONFIGDIR`` at a private temporary folder when matplotlib's own folders
    cannot be written (a read-only home); quiet, and kept between commands, so the font
    cache is built once. Does nothing if matplotlib is already imported."""
    if "matplotlib" in sys.modules or all(_writable(d) for d in _matplotlib_dirs()):
        return
    import tempfile

    uid = os.getuid() if hasattr(os, "getuid") else "user"
    folder = os.path.join(tempfile.gettempdir(), f"shearzone-matplotlib-{uid}")
    try:
        os.makedirs(folder, mode=0o700, exist_ok=True)
        st = os.lstat(folder)
        import stat

        if not stat.S_ISDIR(st.st_mode) or (hasattr(os, "getuid") and st.st_uid != os.getuid()) \
                or not os.access(folder, os.W_OK | os.X_OK):
            raise OSError("not this user's folder")
    except OSError:
        try:
            folder = tempfile.mkdtemp(prefix="shearzone-matplotlib-")
        except OSError:
            return      # no temporary folder either: matplotlib says what it does
    os.environ["MPLCONFIGDIR"] = folder


def format_bytes(n: float) -> str:
    """``n`` bytes with a unit that keeps three significant digits: ``512 bytes``,
    ``1.25 MiB``, ``40.0 GiB``."""
    if not math.isfinite(n):
        return f"{n} bytes"
    if n < 1024:
        return f"{int(n)} byte{'' if int(n) == 1 else 's'}"
    for unit in ("KiB", "MiB", "GiB", "TiB", "PiB"):
        n /= 1024
        if n < 1024 or unit == "PiB":
            return f"{n:.3g} {unit}" if n < 1000 else f"{n:.0f} {unit}"
    raise AssertionError("unreachable")  # pragma: no cover
