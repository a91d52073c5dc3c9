"""Compiled DAG engine for directed scenes (numba).

On a directed lattice every move has ``dr <= 0`` and ``dh >= 0`` (not both
zero), so visiting the sites by decreasing ``r`` and, within a column, by
increasing ``h`` is a topological order: every arc goes from an earlier site
to a later one. One pass in that order relaxes each arc once (``D[head] =
min(D[head], D[tail] + w)``) from the source, with the graph's own CSR and
weights, so the cost rule and the stencil come from :class:`RadialCutGraph`
unchanged and nothing is copied. Each site's value is ``D[pred] + w`` in one
addition, as in the scipy oracle. Ties: the first relaxation found wins.

Needs numba (the ``fast`` extra); without it :meth:`NumbaDagEngine.unsupported`
says so.
"""

from __future__ import annotations

import functools

import numpy as np

from .band import Band, band_from_nodes
from .engines import Engine, register_engine
from .graph import RadialCutGraph
from .incremental import numba_missing
from .scene import Scene

__all__ = ["NumbaDagEngine"]


class NumbaDagEngine(Engine):
    """One compiled topological sweep over the directed lattice's CSR."""

    name = "dag-numba"

    def __init__(self):
        self._scene = None

    def unsupported(self, scene: Scene) -> str | None:
        if scene.paths != "directed":
            return "it needs paths='directed' (a free lattice has cycles; use 'incremental')"
        return numba_missing()

    def _prepare(self, graph: RadialCutGraph) -> None:
        scene = graph.scene
        nh = scene.fill_height + 1
        rank = lambda n: (scene.split_radius - n // nh) * nh + n % nh  # noqa: E731
        live = ~graph.is_sink_arc
        if not np.all(rank(graph.head[live]) > rank(graph.tail[live])):  # pragma: no cover
            raise RuntimeError("directed lattice arcs do not follow the sweep order")
        idx = np.int32 if graph.n_arcs < 2**31 - 1 else np.int64
        self._ptr = graph.indptr.astype(idx)
        self._head = graph.head.astype(idx)
        n = graph.n_nodes
        self._D = np.empty(n)
        self._pred = np.empty(n, dtype=idx)
        self._nodes = np.empty(n, dtype=np.int64)
        self._scene = scene
        self._n_arcs = graph.n_arcs

    def solve(self, graph: RadialCutGraph) -> Band:
        scene = graph.scene
        self.check(scene)
        if self._scene != scene or self._n_arcs != graph.n_arcs:
            self._prepare(graph)
        k = _kernels()
        m = k.sweep(scene.split_radius, scene.fill_height + 1, graph.source, graph.sink,
                    self._ptr, self._head, graph.weight, self._D, self._pred, self._nodes)
        cost = self._D[graph.sink]
        if m < 0 or not np.isfinite(cost):
            raise RuntimeError("no path from the split point to a target "
                               "(costs overflowed to inf?)")
        return band_from_nodes(scene, self._nodes[:m][::-1], cost, self.name)


@functools.lru_cache(maxsize=None)
def _kernels():
    from numba import njit

    @njit(cache=True, nogil=True, boundscheck=False)
    def sweep(rs, nh, source, sink, ptr, head, w, D, pred, nodes):
        D[:] = np.inf
        pred[:] = -1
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
                        pred[x] = v
        # the band, target first (the sink excluded)
        m = 0
        x = pred[sink]
        while x >= 0:
            if m >= nodes.size:
                return -1
            nodes[m] = x
            m += 1
            x = pred[x]
        if m == 0 or nodes[m - 1] != source:
            return -1
        return m

    class K:
        pass

    k = K()
    k.sweep = sweep
    return k


register_engine("dag-numba", NumbaDagEngine)
