"""``scipy``: ``scipy.sparse.csgraph.dijkstra`` from the split point, the correctness oracle."""

from __future__ import annotations

from .base import Engine, ForwardField

__all__ = ["ScipyEngine"]


class ScipyEngine(Engine):
    """csgraph Dijkstra on the graph's CSR matrix (explicit zero weights kept); every variant."""

    name = "scipy"
    speed_rank = {"directed": 3, "free": 1}

    @classmethod
    def memory(cls, scene, nodes, arcs, idx):
        """Distances, predecessors and csgraph's heap node (about 64 bytes) per node."""
        return (8 + 4 + 64 + 8) * nodes

    def compute(self, graph) -> ForwardField:
        from ..band_rule import forward_costs

        return ForwardField(forward_costs(graph))
