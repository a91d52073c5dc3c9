"""``heapq``: Dijkstra from the split point with Python's heapq, as an engine of its own wheel.

The whole of an engine: what it serves (the class attributes), what it holds (``memory``)
and the forward costs it computes (``compute``); the package's band rule turns them into
the band, so the band is the oracle's, site for site and bit for bit.
"""

from __future__ import annotations

import heapq
import math

import numpy as np

from shearzone_graph.engines import Engine, ForwardField

__all__ = ["HeapqEngine"]


class HeapqEngine(Engine):
    """A lazy binary-heap Dijkstra over the graph's CSR arrays (every variant; slow)."""

    name = "heapq"
    speed_rank: dict = {}          # never chosen by engine="auto"

    @classmethod
    def memory(cls, scene, nodes, arcs, idx):
        """The costs and the settled marks, per node, and the heap's entries (one per arc
        at worst, as Python tuples of about 64 bytes)."""
        return 9 * nodes + 64 * arcs

    def compute(self, graph) -> ForwardField:
        indptr, head, weight = graph.indptr, graph.head, graph.weight
        D = np.full(graph.n_nodes, math.inf)
        done = np.zeros(graph.n_nodes, dtype=bool)
        D[graph.source] = 0.0
        heap = [(0.0, graph.source)]
        while heap:
            d, v = heapq.heappop(heap)
            if done[v]:
                continue
            done[v] = True
            for a in range(indptr[v], indptr[v + 1]):
                x = head[a]
                nd = d + weight[a]           # one float64 addition, as the band rule reads it
                if nd < D[x]:
                    D[x] = nd
                    heapq.heappush(heap, (nd, x))
        return ForwardField(D)
