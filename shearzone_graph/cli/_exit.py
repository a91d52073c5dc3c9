"""How a ``shearzone`` command ends: signals, the state of an interrupt, standard output.

SIGTERM and SIGHUP (a closed terminal) unwind like Ctrl-C (:class:`Interrupted`); an interrupt that Python would
swallow in a finaliser is sent again (:func:`unraisable`); once an interrupt has had
its one line, :func:`leave_after_interrupt` leaves with its status whatever the
interpreter's teardown does; a failed write to standard output is told apart from a
failed file (:class:`GuardedStdout`). :func:`~shearzone_graph.cli.kit.guarded` is the
one caller that records an interrupt here.
"""

from __future__ import annotations

import io
import os
import signal
import sys

__all__ = ["READY_ENV", "Interrupted", "install_signal_handlers", "unraisable",
           "leave_after_interrupt", "GuardedStdout", "StreamError", "stdout_to_devnull", "say",
           "reset", "record_interrupt", "started_as_the_command", "TERMINATING"]

#: The signals that unwind a command as :class:`Interrupted`: SIGTERM (``kill PID``, a batch
#: system) and SIGHUP (the terminal closed; left alone when ignored, as under ``nohup``).
TERMINATING = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))

#: Environment variable naming a file the command creates once it handles interrupts
#: (so a supervisor, or a test, knows when a signal gets the one-line answer).
READY_ENV = "SHEARZONE_READY_FILE"

#: Set once an interrupt has been reported: the process is on its way out.
stopping = False
#: The exit status of the interrupt reported, for :func:`leave_after_interrupt`.
interrupt_status: int | None = None


class Interrupted(KeyboardInterrupt):
    """SIGTERM (or another terminating signal) turned into an unwinding exception."""

    def __init__(self, signum: int):
        super().__init__(f"signal {signum}")
        self.signum = signum


def reset() -> None:
    """Forget a reported interrupt (``main()`` called from Python, which carries on)."""
    global stopping, interrupt_status, _starting
    stopping, interrupt_status, _starting = False, None, False


def record_interrupt(status: int) -> None:
    """An interrupt has had its line: the process leaves with ``status``."""
    global stopping, interrupt_status
    stopping, interrupt_status = True, status


#: Imports running in the main thread, and the signals that arrived during them.
_importing = 0
_deferred: list = []
#: The command is starting (from its first import to :func:`~.kit.guarded`'s ``try``): a
#: signal waits until it can be answered in one line.
_starting = False


def _interrupt(signum: int):
    _deferred.clear()
    if signum == signal.SIGINT:
        raise KeyboardInterrupt
    raise Interrupted(signum)


def _terminated(signum, frame):
    """SIGTERM's (and Ctrl-C's) handler: unwind now, or as soon as an import is done.

    An exception raised inside an import can leave a compiled module half made (numpy then
    refuses to load again: "cannot load module more than once per process"), and some
    libraries turn it into an ``ImportError`` that an optional import swallows, so the
    interrupt would be lost. Inside an import the signal waits for its end.
    """
    if _importing or _starting:
        _deferred.append(signum)
        return
    _interrupt(signum)


def _deferring_import(original):
    import threading

    main = threading.main_thread()

    def __import__(name, globals=None, locals=None, fromlist=(), level=0):
        global _importing
        if threading.current_thread() is not main:
            return original(name, globals, locals, fromlist, level)
        _importing += 1
        try:
            return original(name, globals, locals, fromlist, level)
        finally:
            _importing -= 1
            if not _importing and not _starting and _deferred:
                _interrupt(_deferred[0])

    __import__.defers_interrupts = True
    return __import__


def _resend(signum: int) -> None:
    if not stopping:
        os.kill(os.getpid(), signum)


def unraisable(hook):
    """``sys.unraisablehook`` that gives a swallowed interrupt a second chance.

    An interrupt that lands in a finaliser or a weakref callback (logging's,
    the garbage collector's) is "ignored" by Python and the program would
    carry on; the signal is sent again, to land where it can unwind.
    """
    def on_unraisable(unraisable):
        exc = unraisable.exc_value
        if stopping:
            # The interrupt has had its one line: what a half-done import or a finaliser
            # raises while the interpreter winds down is a consequence, not news.
            return
        if isinstance(exc, KeyboardInterrupt):
            import threading

            # from another thread: the handler then runs in the main thread's own code;
            # not once the interrupt has been reported (it would land in the interpreter's
            # shutdown, where the default action kills the process)
            t = threading.Timer(0.01, _resend, (getattr(exc, "signum", signal.SIGINT),))
            t.daemon = True
            t.start()
            return
        hook(unraisable)

    on_unraisable.wraps_interrupts = True
    return on_unraisable


def started_as_the_command() -> bool:
    """Whether this interpreter was started as the ``shearzone`` command: its console script,
    or ``python -m shearzone_graph.cli`` (read from ``sys.orig_argv``)."""
    args = iter(getattr(sys, "orig_argv", [])[1:])
    for a in args:
        if a == "-m":
            return next(args, "") == "shearzone_graph.cli"
        if a.startswith("-m"):
            return a[2:] == "shearzone_graph.cli"
        if a in ("-X", "-W"):
            next(args, None)
        elif a == "-c" or not a.startswith("-"):
            break
    path = getattr(sys.modules.get("__main__"), "__file__", None) or ""
    return os.path.basename(path) in ("shearzone", "shearzone-script.py")


def install_signal_handlers(announce: bool = True, defer: bool = False,
                            starting: bool = False) -> None:
    """SIGTERM (a batch system's kill, ``kill PID``) and SIGHUP (a closed terminal) unwind
    like Ctrl-C: workers are stopped, stores closed, a run's checkpoint written; runs
    already committed stay committed. SIGHUP is left ignored if it is (``nohup``).

    With ``announce``, the caller's ready file (``SHEARZONE_READY_FILE``) is created last;
    only :func:`~shearzone_graph.cli.kit.guarded` announces, from inside its ``try``, so a
    signal that arrives as the file appears still gets the one line.

    With ``defer`` (a process that is the command: the console script, a tool started
    by ``shearzone validate``/``bench``), Ctrl-C and SIGTERM that arrive during an import
    act when it is done (:func:`_terminated`); ``main()`` called from Python leaves the
    caller's imports and Ctrl-C alone.

    With ``starting`` (the console script, from the import of :mod:`shearzone_graph.cli`
    on), every such signal waits until a later call without it (the one inside
    :func:`~shearzone_graph.cli.kit.guarded`'s ``try``), which then raises the first: an
    interrupt at start-up is one line, never a traceback out of an import."""
    global _starting
    if starting:              # before the handlers: none of them may raise from here on
        _starting = True
    try:
        signal.signal(signal.SIGTERM, _terminated)
        for sig in TERMINATING[1:]:    # SIGHUP: not when ignored (nohup)
            if signal.getsignal(sig) in (signal.SIG_DFL, _terminated):
                signal.signal(sig, _terminated)
        if defer and signal.getsignal(signal.SIGINT) in (signal.SIG_DFL,
                                                          signal.default_int_handler):
            signal.signal(signal.SIGINT, _terminated)
        elif signal.getsignal(signal.SIGINT) is signal.SIG_DFL:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    except ValueError:  # not the main thread (embedded use): leave the handlers alone
        pass
    if defer:
        import builtins

        if not getattr(builtins.__import__, "defers_interrupts", False):
            builtins.__import__ = _deferring_import(builtins.__import__)
    if not getattr(sys.unraisablehook, "wraps_interrupts", False):
        sys.unraisablehook = unraisable(sys.unraisablehook)
    ready = os.environ.get(READY_ENV) if announce else None
    if ready:
        try:
            from pathlib import Path

            Path(ready).touch()
        except (OSError, ValueError):
            pass
    if not starting and _starting:   # the caller answers in one line from here: what waited acts
        _starting = False
        if _deferred and not _importing:
            _interrupt(_deferred[0])


class StreamError(OSError):
    """Standard output could not take what was written to it."""


class GuardedStdout:
    """``sys.stdout`` of the console script: a failed write or flush raises
    :class:`StreamError`, so :func:`~shearzone_graph.cli.kit.guarded` can tell it from a
    file that failed."""

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        try:
            return self._stream.write(text)
        except OSError as exc:
            raise StreamError(exc.errno, exc.strerror) from exc

    def flush(self):
        try:
            return self._stream.flush()
        except OSError as exc:
            raise StreamError(exc.errno, exc.strerror) from exc

    def __getattr__(self, name):
        return getattr(self._stream, name)


def stdout_to_devnull() -> None:
    """Point stdout at /dev/null, so that the interpreter's flush at exit is quiet."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError, io.UnsupportedOperation):
        pass


def say(line: str) -> None:
    """``line`` on stderr, if stderr can take it (``2> /dev/full`` cannot)."""
    try:
        print(line, file=sys.stderr)
        sys.stderr.flush()
    except (OSError, ValueError):
        pass


def leave_after_interrupt() -> None:
    """``atexit``, last: once an interrupt has been reported, leave with its status.

    A ``KeyboardInterrupt`` that passed through some C code on its way (an
    import, in the first second) leaves a mark in the interpreter, which then
    kills itself with SIGINT at exit, after the one line: status -2 instead of
    130. The other exit handlers have run by now; what remains is the
    interpreter's own teardown, whose finalisers have nothing to say.
    """
    if interrupt_status is not None:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except (OSError, ValueError):
                pass
        os._exit(interrupt_status)


if started_as_the_command():
    # the console script (or ``python -m shearzone_graph.cli``) imports this module first,
    # before the rest of the command: from here on an interrupt is one line, never a
    # traceback out of an import (:func:`install_signal_handlers`, ``starting``)
    install_signal_handlers(announce=False, defer=True, starting=True)
