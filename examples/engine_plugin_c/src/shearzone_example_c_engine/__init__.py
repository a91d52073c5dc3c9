"""``csweep``: Dijkstra from the split point in C, as an engine of its own wheel.

The compiled part (``_csweep.c``) takes the CSR arrays the engine is handed
(``graph.indptr``, ``graph.head``, ``graph.weight``) and fills the forward costs; this
module declares what the engine serves and what it holds, and hands the costs to the
package's band rule, so the band is the oracle's, site for site and bit for bit.
"""

from __future__ import annotations

import numpy as np

from shearzone_graph.engines import Engine, ForwardField

from ._csweep import forward_costs

__all__ = ["CSweepEngine"]


class CSweepEngine(Engine):
    """A binary-heap Dijkstra in C over the graph's CSR arrays (every variant)."""

    name = "csweep"
    speed_rank: dict = {}          # never chosen by engine="auto"

    @classmethod
    def memory(cls, scene, nodes, arcs, idx):
        """The costs and settled marks per node, and the heap's entries (16 bytes, one per
        arc at worst)."""
        return 9 * nodes + 16 * (arcs + 1)

    def compute(self, graph) -> ForwardField:
        D = np.empty(graph.n_nodes)
        forward_costs(graph.indptr, graph.head, graph.weight, int(graph.source), D)
        return ForwardField(D)
