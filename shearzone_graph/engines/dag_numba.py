"""``dag-numba``: one compiled topological sweep over a directed scene's CSR."""

from __future__ import annotations

import functools

import numpy as np

from .base import Engine, ForwardField

__all__ = ["NumbaDagEngine"]


class NumbaDagEngine(Engine):
    """Columns by decreasing ``r``, each by increasing ``h``: a topological order of the
    directed lattice, so one pass relaxing each arc once gives the forward costs."""

    name = "dag-numba"
    paths = ("directed",)
    requires = ("numba",)

    def __init__(self):
        super().__init__()
        self._scene = None

    def _prepare(self, graph) -> None:
        scene = graph.scene
        # Every arc (r, h) -> (r + dr, h + dh) raises the sweep rank (R_s - r) n_h + h by
        # -dr n_h + dh, which is > 0 for every directed move (dr <= 0, dh >= 0, not both 0,
        # |dh| < n_h): checking the moves checks every arc, in O(1) per call.
        m = scene.moves
        if not np.all((-m[:, 0] * (scene.fill_height + 1) + m[:, 1] > 0)
                      & (m[:, 0] <= 0) & (m[:, 1] >= 0)):  # pragma: no cover
            raise RuntimeError("directed lattice arcs do not follow the sweep order")
        idx = np.int32 if graph.n_arcs < 2**31 - 1 else np.int64
        # the graph's own (shared, read-only) topology arrays: no copy when the dtype fits
        self._ptr = graph.indptr.astype(idx, copy=False)
        self._head = graph.head.astype(idx, copy=False)
        self._D = np.empty(graph.n_nodes)
        self._scene = scene
        self._n_arcs = graph.n_arcs

    def compute(self, graph) -> ForwardField:
        scene = graph.scene
        if self._scene != scene or self._n_arcs != graph.n_arcs:
            self._prepare(graph)
        _kernel()(scene.split_radius, scene.fill_height + 1, graph.source,
                  self._ptr, self._head, graph.weight, self._D)
        return ForwardField(self._D)


@functools.lru_cache(maxsize=None)
def _kernel():
    from ._numba import jit

    @jit()
    def sweep(rs, nh, source, ptr, head, w, D):
        D[:] = np.inf
        D[source] = 0.0
        for r in range(rs, -1, -1):
            base = r * nh
            for h in range(nh):
                v = base + h
                dv = D[v]
                if dv == np.inf:
                    continue
                for q in range(ptr[v], ptr[v + 1]):
                    x = head[q]
                    c = dv + w[q]
                    if c < D[x]:
                        D[x] = c

    return sweep
