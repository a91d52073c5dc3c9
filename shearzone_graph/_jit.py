"""The one way the package compiles a kernel: numba's ``njit``, cached on disk, without the GIL.

Every kernel of the package (the engines', the observables', the refresh rule's, the graph's
weights) is compiled with :func:`jit`, and whether numba is there is asked of
:func:`numba_missing` alone.
"""

from __future__ import annotations

import functools
import importlib.util

from ._signals import held

__all__ = ["numba_missing", "jit"]


def numba_missing() -> str | None:
    """``None`` if numba can be imported and compiles, else a sentence saying why not.

    With ``NUMBA_DISABLE_JIT=1`` (numba's debugging switch) numba compiles nothing: the
    parts that have a numpy form of their kernels use it, as without numba (faster than
    numba's plain-Python run of the loops); the compiled engines, which have none, run
    their kernels as plain Python (:func:`_compiled_whole` leaves them as they are).
    """
    if importlib.util.find_spec("numba") is None:
        return ("it needs numba, which is not installed "
                "(pip install 'shearzone-graph[fast]' or pip install numba)")
    from .environment import jit_disabled

    if jit_disabled():
        return "numba's compiler is switched off (NUMBA_DISABLE_JIT)"
    return None


@functools.lru_cache(maxsize=None)
def jit():
    """The decorator every kernel of the package is compiled with (cached on disk, no GIL;
    compiled whole: :func:`_compiled_whole`).

    numba is imported with Ctrl-C and SIGTERM held: numba turns any exception raised inside
    its import (the interrupt's, too) into an ``ImportError`` naming one of its modules, which
    would read as a broken install; held, the interrupt acts once the import is done.
    """
    with held():
        from numba import njit

    compile_ = njit(cache=True, nogil=True, boundscheck=False)

    def decorate(fn):
        return _compiled_whole(compile_(fn))

    return decorate


def _compiled_whole(dispatcher):
    """``dispatcher``, whose compilation (or load from the disk cache) at a first call runs
    with Ctrl-C and SIGTERM held.

    An interrupt inside numba's compiler leaves the kernel half made: every later call, and
    every kernel that calls it, fails with "RuntimeError: no compiled object yet for
    <Library ...>", and a sweep reported its runs as failed before the interrupt's line. Held,
    the compilation finishes (or the cached kernel loads) and the interrupt then acts, as a
    plain ``KeyboardInterrupt`` out of the call. numba's dispatcher looks
    ``_compile_for_args`` up on the object at every call that finds no compiled version, so
    the wrapper sits on the instance and costs nothing once the kernel is compiled.
    With ``NUMBA_DISABLE_JIT=1``, ``njit`` gives the plain function back: it is returned as
    it is.
    """
    compile_for_args = getattr(dispatcher, "_compile_for_args", None)
    if compile_for_args is None:     # NUMBA_DISABLE_JIT=1: njit gave the plain function back
        return dispatcher

    def _compile_for_args(*args, **kws):
        with held():
            return compile_for_args(*args, **kws)

    dispatcher._compile_for_args = _compile_for_args
    return dispatcher
