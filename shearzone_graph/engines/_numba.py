"""Shared helpers of the compiled engines: whether numba is there, and one way to compile."""

from __future__ import annotations

import functools
import importlib.util

__all__ = ["numba_missing", "jit", "read_path"]


def numba_missing() -> str | None:
    """``None`` if numba can be imported, else a sentence saying how to get it."""
    if importlib.util.find_spec("numba") is None:
        return ("it needs numba, which is not installed "
                "(pip install 'shearzone-graph[fast]' or pip install numba)")
    return None


@functools.lru_cache(maxsize=None)
def jit():
    """The decorator every kernel of the package is compiled with (cached on disk, no GIL)."""
    from numba import njit

    return njit(cache=True, nogil=True, boundscheck=False)


def read_path(succ, source, sink, nodes):
    """Nodes from the source along ``succ`` up to (without) the sink; -1 if broken.

    Kernel source shared by the compiled engines (each compiles it with :func:`jit`
    in its ``_kernels()``); plain Python here, so it also runs without numba.
    """
    x = source
    m = 0
    while x != sink:
        if x < 0 or m >= nodes.size:
            return -1
        nodes[m] = x
        m += 1
        x = succ[x]
    return m
