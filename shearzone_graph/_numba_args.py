"""How arrays are handed to the compiled kernels."""

from __future__ import annotations

import numpy as np

__all__ = ["readonly"]


def readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (no copy).

    numba compiles a kernel once for each combination of its arguments' flags, read-only or
    not. The kernels that see arrays of both kinds (a band's own sites are read-only, arrays
    built from them are not) are called with read-only views only, so each is compiled once
    per process instead of twice.
    """
    v = a.view()
    v.flags.writeable = False
    return v
