"""``networkx``: Dijkstra on the networkx ``DiGraph`` view; slow and transparent, for teaching."""

from __future__ import annotations

import numpy as np

from .base import Engine, ForwardField

__all__ = ["NetworkxEngine"]


class NetworkxEngine(Engine):
    """``networkx.single_source_dijkstra_path_length`` from the split point; every variant.

    networkx sums ``dist[u] + weight`` from the source, the same forward costs
    as csgraph, so the band rule applies to its distances unchanged.
    """

    name = "networkx"

    @classmethod
    def memory(cls, scene, nodes, arcs, idx):
        """Python objects: about 600 bytes a node and 1 KiB an arc."""
        return 600 * nodes + 1000 * arcs

    def compute(self, graph) -> ForwardField:
        import networkx as nx

        G = graph.to_networkx()
        dist = nx.single_source_dijkstra_path_length(G, tuple(graph.scene.source), weight="weight")
        D = np.full(graph.n_nodes, np.inf)
        nh = graph.scene.fill_height + 1
        for label, d in dist.items():
            D[graph.sink if label == "sink" else label[0] * nh + label[1]] = d
        return ForwardField(D)
