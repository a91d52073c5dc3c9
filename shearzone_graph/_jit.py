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
    """``None`` if numba can be imported, else a sentence saying how to get it."""
    if importlib.util.find_spec("numba") is None:
        return ("it needs numba, which is not installed "
                "(pip install 'shearzone-graph[fast]' or pip install numba)")
    return None


@functools.lru_cache(maxsize=None)
def jit():
    """The decorator every kernel of the package is compiled with (cached on disk, no GIL).

    numba is imported with Ctrl-C and SIGTERM held: numba turns any exception raised inside
    its import (the interrupt's, too) into an ``ImportError`` naming one of its modules, which
    would read as a broken install; held, the interrupt acts once the import is done.
    """
    with held():
        from numba import njit

    return njit(cache=True, nogil=True, boundscheck=False)
