"""The ``shearzone`` command: one parser, one subcommand per tool.

Subcommands: ``run`` (one scene: summary, JSON, CSV profiles, figure),
``sweep`` (a TOML grid into the result store, on a process pool or a Dask
cluster), ``export`` (the store as CSV or Parquet), ``continuum`` (the
alpha = 1 Unger curves), ``conformance`` (the corpus of cases for engines written
elsewhere, and its checker), ``validate`` (the paper's figures, ``python -m
validation`` of a checkout) and ``bench`` (the engine benchmarks, ``python -m
benchmarks`` of a checkout).

Bad input (a value out of range, an unknown engine or variant, a malformed
TOML file, an output folder that cannot be written) is reported in one line
naming the field and the value, with exit status 2, before anything is
computed or written. An interrupt (Ctrl-C, SIGTERM) at any moment, start-up
included, ends with one line and exit status 128 + the signal number (130
for Ctrl-C). See ``docs/cli.md``.

The package holds one module per subcommand (:mod:`.run`, :mod:`.sweep`,
:mod:`.export`, :mod:`.continuum`, :mod:`.conformance`, and :mod:`.tools` for
``validate`` and ``bench``), what ``run`` writes (:mod:`.outputs`), and the kit
they are built with (:mod:`.kit`: the parser, argument types, writable-path
checks and :func:`~.kit.guarded`; :mod:`._exit`: signals and the exit status).

Adding a subcommand: write a module with ``add_NAME(sub, common)``, which calls
``sub.add_parser("NAME", parents=[common], ...)`` and sets ``func=`` to a
``cmd_NAME(args) -> int``, and list it in :data:`_COMMANDS`. Errors raised as
:class:`~.kit.InputError` (or any error type in :func:`~.kit.user_errors`) become
the one-line exit-2 message.

The tools that live outside the package (``validation/``, ``benchmarks/``)
import :mod:`shearzone_graph.cli.kit` alone.
"""

from __future__ import annotations

# first: in the shearzone command, importing _exit installs its signal handlers, and a signal
# from here to guarded()'s try waits, then gets its one line
from . import _exit  # isort: skip

import argparse
import signal
import sys

from .conformance import add_conformance
from .continuum import add_continuum
from .export import add_export
from .kit import (PROG_ENV, READY_ENV, InputError, Parser, float_between, guarded, int_at_least,
                  setup_logging, tool_prog, writable_file, writable_folder)
from .run import DEFAULT_HEIGHT_RATIO as DEFAULT_HEIGHT_RATIO
from .run import DEFAULT_REPLICAS as DEFAULT_REPLICAS
from .run import DEFAULT_SCENE, add_run
from .sweep import add_sweep
from .tools import PASSTHROUGH, add_tools

__all__ = ["main", "build_parser", "DEFAULT_SCENE", "InputError", "Parser", "tool_prog",
           "guarded", "int_at_least", "float_between", "writable_folder", "writable_file",
           "PROG_ENV", "READY_ENV"]

#: The subcommands, in the order ``shearzone --help`` lists them.
_COMMANDS = (add_run, add_sweep, add_export, add_continuum, add_conformance, add_tools)
#: Subcommands whose arguments belong to a tool run in a subprocess.
_PASSTHROUGH = PASSTHROUGH


def __getattr__(name: str):
    if name == "NUMBER_KEYS":   # the --json numbers; analysis is not loaded at start-up
        from ..analysis import NUMBER_KEYS

        return NUMBER_KEYS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# --- parser -------------------------------------------------------------------------------
def _version() -> str:
    from .._version import __version__

    return __version__


class _CommandListFormatter(argparse.HelpFormatter):
    """Keeps every command's help on its own line (``conformance`` is the longest name)."""

    def __init__(self, prog, **kw):
        super().__init__(prog, **kw)
        self._action_max_length = max(self._action_max_length, 4 + len("conformance"))


def build_parser() -> argparse.ArgumentParser:
    """The ``shearzone`` parser, every subcommand included."""
    common = Parser(add_help=False)
    g = common.add_argument_group("messages")
    g.add_argument("-v", "--verbose", action="count", default=0,
                   help="more messages (-vv for debugging)")
    g.add_argument("-q", "--quiet", action="count", default=0,
                   help="only errors; no summary, no progress bar")

    p = Parser(prog="shearzone",
               formatter_class=_CommandListFormatter,
               description="The lattice model of shear zones in split-bottom granular flow "
                           "(Torok, Unger, Kertesz, Wolf, PRE 75, 011305).")
    p.add_argument("--version", action="version", version=f"shearzone-graph {_version()}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for add in _COMMANDS:
        add(sub, common)
    return p


def _subcommand_names(parser) -> list[str]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return list(action.choices)
    return []


def main(argv=None) -> int:
    """Entry point of the ``shearzone`` console script; returns the exit status.

    With no ``argv`` (the console script, ``python -m shearzone_graph.cli``)
    this process is the command, and an interrupt ends it with 128 + the signal
    number whatever the interpreter does at exit.
    """
    owns_process = argv is None
    if owns_process:
        import atexit

        atexit.register(_exit.leave_after_interrupt)   # first registered, so run last
    # guarded() below says when it is ready; the console script defers an interrupt that
    # lands inside an import to the import's end, and one before guarded()'s try to that try
    _exit.install_signal_handlers(announce=False, defer=owns_process, starting=owns_process)
    if owns_process:
        # an ASCII-only terminal or PYTHONIOENCODING=ascii: what cannot be encoded is escaped,
        # not a UnicodeEncodeError after the work is done
        for stream in (sys.stdout, sys.stderr):
            if hasattr(stream, "reconfigure"):
                stream.reconfigure(errors="backslashreplace")
        if not isinstance(sys.stdout, _exit.GuardedStdout) and sys.stdout is not None:
            sys.stdout = _exit.GuardedStdout(sys.stdout)
    argv = sys.argv[1:] if argv is None else list(argv)
    command = argv[0] if argv and not argv[0].startswith("-") else None

    def work() -> int:
        if command in _PASSTHROUGH:
            # The tool owns its arguments (and its --help): hand it everything after the name.
            return _PASSTHROUGH[command](argparse.Namespace(command=command, rest=argv[1:]))
        parser = build_parser()
        try:
            args = parser.parse_args(argv)
        except SystemExit as exc:  # argparse: --help, --version, or a usage error (status 2)
            return int(exc.code or 0)
        if not getattr(args, "func", None):
            names = ", ".join(n for n in _subcommand_names(parser))
            raise InputError(f"COMMAND: give one of {names} ('shearzone --help' says what "
                             "each does)")
        args.verbosity = args.verbose - args.quiet
        setup_logging(args.verbosity)
        return args.func(args)

    status = guarded("shearzone" + (f" {command}" if command else ""), work)
    if not owns_process:   # called from Python, which carries on after an interrupt
        _exit.reset()
    else:
        # The work is done and its status known. A signal from now on would find the
        # interpreter's teardown, which puts the default action back for every handler set
        # from Python (not for SIG_IGN), and kill the process with no line (status -15): it
        # is ignored instead, and the command leaves with its own status, as if it had ended
        # a moment before the signal. (Masking would not do: numpy's BLAS threads would
        # take the signal.)
        for sig in (signal.SIGINT, *_exit.TERMINATING):
            if signal.getsignal(sig) is not signal.SIG_DFL:
                signal.signal(sig, signal.SIG_IGN)
    return status
