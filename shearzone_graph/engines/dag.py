"""``dag``: an anti-diagonal numpy sweep for directed scenes (dynamic programming on a DAG)."""

from __future__ import annotations

import numpy as np

from .base import Engine, ForwardField

__all__ = ["DagEngine"]


class DagEngine(Engine):
    """Anti-diagonal sweep for directed scenes.

    Every directed move ``(dr, dh)`` (``dr <= 0 <= dh``) raises the anti-diagonal
    index ``d = (R_s - r) + h`` by ``|dr| + dh >= 1``, so diagonals are settled in
    order, each from earlier ones only: one vectorised min over the moves per
    diagonal and no priority queue. Each cost is ``D[pred] + w`` in one
    addition, as in Dijkstra, so the forward costs are the oracle's bit for bit.
    The arc weights are the graph's own (gathered, never recomputed).
    """

    name = "dag"
    paths = ("directed",)
    speed_rank = {"directed": 2}

    @classmethod
    def memory(cls, scene, nodes, arcs, idx):
        """The skewed sweep arrays (one row per diagonal) and a cost per node."""
        n_d = scene.split_radius + scene.fill_height + 1
        n_h = scene.fill_height + 1
        return 8 * n_d * (n_h + 2) * (len(scene.moves) + 5) + 8 * nodes

    def __init__(self):
        super().__init__()
        self._ws = None

    def compute(self, graph) -> ForwardField:
        if self._ws is None or self._ws.scene != graph.scene:
            self._ws = _DagWorkspace(graph)
        return ForwardField(self._ws.costs(graph))


class _DagWorkspace:
    """Index maps and buffers of the sweep, built once per scene.

    Skewed layout: row ``d`` holds the sites with ``(R_s - r) + h = d``, indexed
    by ``h``, so each predecessor diagonal is a contiguous slice. ``W[i][d, h]``
    is the weight of move ``i`` *into* the site on diagonal ``d`` at height
    ``h``, gathered from the graph's CSR positions (``inf`` where there is no arc).
    """

    def __init__(self, graph):
        scene = self.scene = graph.scene
        rs, H = scene.split_radius, scene.fill_height
        self.n_h, self.n_d = n_h, n_d = H + 1, rs + H + 1
        moves = [tuple(map(int, m)) for m in scene.moves]
        self.lags = [(-dr) + dh for dr, dh in moves]
        self.dhs = [dh for _, dh in moves]
        # For each move: CSR positions of its arcs and the skewed index of their heads.
        tail, head = graph.tail, graph.head
        live = ~graph.is_sink_arc
        r_t, h_t = np.divmod(tail, n_h)
        r_h, h_h = np.divmod(np.where(live, head, 0), n_h)
        dr, dh = r_h - r_t, h_h - h_t
        self.gather = []
        for mr, mh in moves:
            pos = np.flatnonzero(live & (dr == mr) & (dh == mh))
            d = (rs - r_h[pos]) + h_h[pos]
            self.gather.append((pos, d, h_h[pos]))
        self.W = [np.full((n_d, n_h), np.inf) for _ in moves]
        self.P = max(self.dhs)              # dead columns padding D on the left
        self.Dp = np.empty((n_d, n_h + self.P))
        self.tmp = np.empty((len(moves), n_h))
        self.d_of = ((rs - np.arange(rs + 1))[:, None] + np.arange(n_h)[None, :]).ravel()
        self.h_of = np.tile(np.arange(n_h), rs + 1)
        self.targets = np.flatnonzero(graph.is_target)

    def costs(self, graph) -> np.ndarray:
        n_h, n_d, P = self.n_h, self.n_d, self.P
        w = graph.weight
        for W, (pos, d, h) in zip(self.W, self.gather):
            W[d, h] = w[pos]
        Dp = self.Dp
        Dp.fill(np.inf)
        D = Dp[:, P:]
        D[0, 0] = 0.0
        tmp = self.tmp
        minimum_reduce = np.minimum.reduce
        plan = [(i, lag, P - dh) for i, (lag, dh) in enumerate(zip(self.lags, self.dhs))]
        for d in range(1, n_d):
            for i, lag, c0 in plan:
                if d >= lag:
                    np.add(Dp[d - lag, c0: c0 + n_h], self.W[i][d], out=tmp[i])
                else:
                    tmp[i].fill(np.inf)
            minimum_reduce(tmp, 0, None, D[d])  # the ufunc method: np.min's wrapper costs more
        out = np.empty(graph.n_nodes)
        out[:-1] = D[self.d_of, self.h_of]
        # Targets absorb: their arcs to the sink weigh 0, so the sink's cost is their minimum.
        out[-1] = out[self.targets].min()
        return out
