"""Holding Ctrl-C, SIGTERM and SIGHUP over a stretch of code that an interrupt must not cut.

Some stretches cannot be left half-way by an exception: a band that is being
added to the observables (:meth:`~shearzone_graph.dynamics.Simulation.run`),
a process that is being started (the workers of
:class:`~shearzone_graph.executor.LocalExecutor`, the tool that ``shearzone
validate`` runs), a shot of the Fortran integrator, which calls back into
Python and turns an exception there into a failed shot. :func:`held` records
SIGINT, SIGTERM and SIGHUP (a closed terminal) that arrive meanwhile and, once the
stretch is over and the handlers are back, raises the first of them again: it then
acts as it would have acted had it arrived there (a ``KeyboardInterrupt``, the
command's SIGTERM handler, or the default action). A signal that is ignored (SIGHUP
under ``nohup``, SIGINT in a background job) stays ignored.

An interrupt can also come back disguised: a compiled extension that calls back
into Python while a signal handler raises (numba's dispatcher does, while it
types its arguments) returns a result with the ``KeyboardInterrupt`` still set,
and Python reports a ``SystemError`` caused by it. :func:`interrupt_behind`
finds the interrupt behind such an error, so that a caller that reports errors
per run does not report an interrupt as a failed run.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from collections.abc import Iterator

__all__ = ["held", "interrupt_behind"]

#: The signals :func:`held` holds: Ctrl-C, SIGTERM and SIGHUP (a closed terminal, which the
#: commands handle as SIGTERM).
SIGNALS = tuple(getattr(signal, n) for n in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, n))


@contextmanager
def held(wanted: bool = True, *, block_sigint: bool = False) -> Iterator[list[int]]:
    """Hold SIGINT, SIGTERM and SIGHUP for the ``with`` block; yields the signals seen.

    Parameters
    ----------
    wanted : bool
        If false, nothing is held (the signals act at once, as usual) and the
        list stays empty.
    block_sigint : bool
        Also block SIGINT in the kernel's signal mask, which processes forked
        inside the block inherit: a Ctrl-C, sent by the terminal to the whole
        process group, then reaches this process only, which stops the
        children (the executor's workers).

    Only the main thread handles signals in Python; elsewhere this holds
    nothing. On leaving the block, the first signal seen is raised again
    (:func:`signal.raise_signal`), after the previous handlers are back.
    """
    seen: list[int] = []
    if not wanted or threading.current_thread() is not threading.main_thread():
        yield seen
        return
    # an ignored signal stays ignored: recorded, it would end the stretch for nothing
    sigs = [sig for sig in SIGNALS if signal.getsignal(sig) is not signal.SIG_IGN]
    old = [signal.signal(sig, lambda signum, frame: seen.append(signum)) for sig in sigs]
    masked = block_sigint and hasattr(signal, "pthread_sigmask")
    if masked:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield seen
    finally:
        for sig, handler in zip(sigs, old):
            signal.signal(sig, handler)
        if masked:   # a Ctrl-C held in the mask reaches the restored handler now
            signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
        if seen:
            signal.raise_signal(seen[0])


def interrupt_behind(exc: BaseException) -> KeyboardInterrupt | None:
    """The ``KeyboardInterrupt`` that ``exc`` is, or that caused it, else None.

    Follows ``__cause__`` and ``__context__`` (each exception once): a ``SystemError``
    "returned a result with an exception set" carries the interrupt as its cause.
    """
    seen: set[int] = set()
    todo: list[BaseException | None] = [exc]
    while todo:
        e = todo.pop()
        if e is None or id(e) in seen:
            continue
        seen.add(id(e))
        if isinstance(e, KeyboardInterrupt):
            return e
        todo.extend((e.__context__, e.__cause__))
    return None
