"""Shared helpers of the compiled engines: whether numba is there, one way to compile
(both from :mod:`shearzone_graph._jit`), and the path reader their kernels share."""

from __future__ import annotations

from .._jit import jit, numba_missing

__all__ = ["numba_missing", "jit", "read_path"]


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
