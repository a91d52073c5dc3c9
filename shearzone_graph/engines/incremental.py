"""Incremental engine: keep the cost-to-go field from one band to the next.

The band is the shortest path from the split point to the super-sink. Instead
of a fresh Dijkstra from the source for every band, :class:`IncrementalEngine`
keeps ``D[v]``, the cost-to-go from every node ``v`` to the super-sink (one
Dijkstra from the sink on the reversed graph), together with the shortest-path
tree as successor pointers ``succ[v]``. The band is read off the pointers from
the source, and ``D[source]`` is its cost.

After a refresh (the dynamics calls ``graph.update(...)`` and then
``engine.notify(positions)`` with the CSR positions rewritten) only the nodes
whose cost-to-go the changed arcs can affect are recomputed, in one compiled
pass:

1. Classify each changed arc ``u -> v`` (old ``D`` values throughout): a tree
   arc (``succ[u] == v``) with ``w + D[v] > D[u]`` got dearer, so ``u`` and its
   whole subtree (every node whose tree path runs through ``u``) lose their
   values; any arc with ``w + D[v] < D[u]`` is a decrease.
2. Invalidate those subtrees (found through the reversed arcs, following
   ``succ[y] == x``) and give each invalidated node its best value through
   arcs into the still-valid region: the boundary.
3. Apply the decreases, then run Dijkstra on the reversed graph from all
   seeded nodes at once: values propagate outward only while they improve.

Why this is exact: before step 3 every value is the cost of an existing path
under the new weights (an upper bound), and every arc ``y -> x`` that may
violate ``D[y] <= w + D[x]`` has ``y`` or ``x`` in the queue; Dijkstra ends
with every arc consistent, and consistent upper bounds are the distances.
Improvements are strict, so the successor pointers never close a cycle, even
with zero-weight arcs.

Only the band is needed, not the whole field: the propagation stops once the
smallest key in the queue exceeds ``D[source] (1 + 2 TIE_RTOL)``, and the
queue is kept for the next band. Every value stays an upper bound and every
arc that may be inconsistent keeps an endpoint in the queue, so the argument
above still holds, and it makes exact every node whose cost-to-go is at most
that bound: a node with a value too high would have a queued node on its
shortest path with a key no larger than its true cost. That covers the band
and every out-neighbour the band rule's certificate
(:func:`~shearzone_graph.band_rule.canonical_from_reverse`) can find
tied, so the band is the one a complete field gives. Nodes beyond the bound
keep upper bounds until a later band needs them; :meth:`IncrementalEngine.cost_to_go`
completes the field first. The queue holds each node at most once (an indexed
heap: a node whose value changes moves in place), so it needs ``n_nodes``
slots and no stale entries are popped.

Weights are read from the graph's own arrays; the engine keeps a copy of them
in reversed-CSR order, synchronised at the notified positions. Where a node has
all the stencil's moves (every node but the targets, the sink and the lattice's
rim) the kernels read its arcs implicitly instead: neighbours at fixed node
offsets, weights recomputed from a copy of the strengths by the cost rule's
expression, in the graph's order of operations and the CSR's order of arcs, so
values, pointers and queue are the same to the bit. That holds while every
weight is that expression of the strengths: checked over all arcs at a full
solve, and at every refresh on each notified arc (a site whose strength changed
must have all its arcs notified, else they are checked too); a weight written
any other way sends the engine back to the CSR until the next full solve
(:mod:`.incremental_kernels`). A solve with no
notification since the previous one (first call, another graph, or weights
changed without telling) is safe: a new graph gets a full solve, and the same
graph is scanned for changed weights (a full solve if many changed).

The kernels are compiled with numba (the optional ``fast`` extra). Without
numba, :meth:`IncrementalEngine.unsupported` says so and the engine refuses to
run (:class:`~shearzone_graph.engines.EngineUnavailable`).
"""

from __future__ import annotations

import copy

import numpy as np
import scipy.sparse as sp

from .base import Engine, ReverseField
from ..band_rule import TIE_RTOL
from .incremental_kernels import BLOCK_BITS, kernels as _kernels  # noqa: F401

__all__ = ["IncrementalEngine", "ReversedGraph"]

#: Full solve instead of an incremental one when more than this fraction of
#: the arcs changed since the previous band.
FULL_SOLVE_FRACTION = 0.25

#: The propagation stops once the queue's smallest key exceeds
#: ``D[source] * (1 + STOP_RTOL)``: twice the band rule's tie tolerance.
STOP_RTOL = 2 * TIE_RTOL


class ReversedGraph:
    """The reversed arcs of a :class:`RadialCutGraph`, built once per scene.

    ``ptr``, ``tail`` and ``fwd`` list, for each node ``x``, the arcs ``y -> x``
    entering it: ``tail[k] = y`` and ``fwd[k]`` its position in the forward CSR.
    ``pos_of_fwd`` is the inverse map. ``csr`` is the transposed matrix, built
    from explicit arrays (explicit zeros kept, ``nnz`` checked); its ``data``
    is :attr:`weight`, the engine's copy of the weights in reversed order.
    """

    def __init__(self, graph):
        self.scene = graph.scene
        self.n_nodes, self.n_arcs = graph.n_nodes, graph.n_arcs
        # int32 indices where they fit: half the memory traffic in the kernels
        self.idx = idx = np.int32 if graph.n_arcs + graph.n_nodes < 2**31 - 1 else np.int64
        # the topology's in-arc index is this order (a stable sort of the heads), cached
        # per lattice: no sort of the arcs here
        in_pos, in_ptr = graph.topology.in_arcs()
        order = self.fwd = in_pos.astype(idx, copy=False)
        self.tail = graph.tail[order].astype(idx)
        self.ptr = in_ptr.astype(idx, copy=False)
        self.pos_of_fwd = np.empty(self.n_arcs, dtype=idx)
        self.pos_of_fwd[order] = np.arange(self.n_arcs, dtype=idx)
        self.weight = np.ascontiguousarray(graph.weight[order], dtype=np.float64)
        self.csr = sp.csr_matrix((self.weight, self.tail, self.ptr),
                                 shape=(self.n_nodes, self.n_nodes))
        if self.csr.nnz != self.n_arcs or not np.shares_memory(self.csr.data, self.weight):
            raise RuntimeError(f"reversed CSR lost arcs: nnz={self.csr.nnz}, expected "
                               f"{self.n_arcs} (explicit zeros dropped?)")
        # Forward structure, as contiguous arrays for the kernels.
        self.fwd_ptr = np.ascontiguousarray(graph.indptr, dtype=idx)
        self.fwd_head = np.ascontiguousarray(graph.head, dtype=idx)
        self.fwd_tail = np.ascontiguousarray(graph.tail, dtype=idx)
        # the lattice read implicitly (incremental_kernels): node offsets and step lengths of
        # the moves, in the topology's order (offsets ascending, as the heads of a CSR row)
        topo = graph.topology
        self.fwd_move, self.steps = topo.move, np.ascontiguousarray(topo.steps)
        n_h = topo.shape[1]
        self.k = len(topo.moves)
        self.off = np.ascontiguousarray(topo.moves[:, 0] * n_h + topo.moves[:, 1], dtype=np.int64)
        self.st = np.ascontiguousarray(self.steps[: self.k])

    def __deepcopy__(self, memo) -> "ReversedGraph":
        """A copy with its own weights, still its CSR's data (a plain deep copy would part
        them); the index arrays, never written after they are built, are shared."""
        new = copy.copy(self)
        memo[id(self)] = new
        new.weight = self.weight.copy()
        new.csr = sp.csr_matrix((new.weight, self.tail, self.ptr),
                                shape=(self.n_nodes, self.n_nodes))
        memo[id(self.weight)], memo[id(self.csr)] = new.weight, new.csr
        return new

    def matches(self, graph) -> bool:
        return (graph.scene == self.scene and graph.n_arcs == self.n_arcs
                and graph.n_nodes == self.n_nodes)


class IncrementalEngine(Engine):
    """Dynamic shortest paths to the targets, for free and directed scenes.

    Parameters
    ----------
    trust_notify : bool
        If true (default), after :meth:`notify` only the notified positions
        are examined. If false, every solve also scans all weights for
        changes (slower, for debugging callers that may forget a position).

    Attributes
    ----------
    stats : dict
        What the last :meth:`solve` did: ``mode`` (``"full"``,
        ``"incremental"`` or ``"unchanged"``), ``changed_arcs``,
        ``invalidated`` (nodes whose value was dropped), ``settled`` (nodes
        popped from the queue, i.e. recomputed), ``queued`` (entries left in the
        queue for later bands), ``n_nodes``.
    """

    name = "incremental"
    requires = ("numba",)
    speed_rank = {"directed": 1, "free": 0}
    reverse = True

    @classmethod
    def memory(cls, scene, nodes, arcs, idx):
        """D, succ, invalid mark, subtree queue and stack, reversed ptr, the indexed heap (key,
        node, slot), the strengths the weights were checked on and the notified-arc count per
        node; reversed tail, position map and weight copy per arc (its in-arc order is the
        topology's)."""
        return ((8 + idx + 1 + idx + idx + idx + 8 + idx + idx + 8 + 4) * nodes
                + (idx + idx + 8) * arcs)

    def __init__(self, trust_notify: bool = True):
        super().__init__()
        self.trust_notify = trust_notify
        self._rev = None
        self._graph = None
        self._pending = []
        self._notified = False
        self._path_buffer = None
        self._hsize = 0
        self.stats = {}

    # --- Engine interface ---------------------------------------------------
    def notify(self, positions) -> None:
        self._pending.append(np.asarray(positions, dtype=np.int64).ravel())
        self._notified = True

    def compute(self, graph) -> ReverseField:
        k = _kernels()
        if graph is not self._graph or self._rev is None or not self._rev.matches(graph):
            self._attach(graph)
            self._full(k)
        else:
            pos = self._changed_positions(k, graph)
            if pos is None:
                self._full(k)
            elif pos.size == 0:
                self.stats = dict(mode="unchanged", changed_arcs=0, invalidated=0, settled=0,
                                  queued=self._hsize, n_nodes=graph.n_nodes)
            else:
                self._incremental(k, pos)
        self._pending.clear()
        self._notified = False
        return self._field(k, graph)

    # --- state ----------------------------------------------------------------
    def _attach(self, graph) -> None:
        if self._rev is None or not self._rev.matches(graph):
            self._rev = ReversedGraph(graph)
            n = graph.n_nodes
            self.D = np.empty(n)
            idx = self._rev.idx
            self.succ = np.empty(n, dtype=idx)
            self._hkey = np.empty(n)              # the queue: each node at most once
            self._hnode = np.empty(n, dtype=idx)
            self._where = np.full(n, -1, dtype=idx)
            self._hsize = 0
            self._invalid = np.zeros(n, dtype=np.uint8)
            self._queue = np.empty(n, dtype=idx)
            self._stack = np.empty(n, dtype=idx)  # the subtree search's work list
            self._ue = np.empty(n)                # the strengths the weights were checked on
            self._cnt = np.zeros(n, dtype=np.int32)  # notified arcs per changed site
        self._graph = graph
        self._weight = graph.weight  # the graph's live weights (shared with its CSR)
        self._u = graph._u_ext       # and its strengths (the sink's 0 last)
        rule = graph._rule
        self._tf, self._hf = float(rule.tail_factor), float(rule.head_factor)

    def _changed_positions(self, k, graph):
        """Forward positions whose weight changed, or ``None`` for "do a full solve"."""
        rev = self._rev
        if graph.weight is not self._weight:
            return None
        if self._notified and self.trust_notify:
            pos = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
            if pos.size and (pos.min() < 0 or pos.max() >= rev.n_arcs):
                self._graph = None          # state unknown now: the next solve is a full one
                self._pending.clear()
                self._notified = False
                raise ValueError("notified positions out of range of the graph's arcs")
        else:
            # No (trusted) notification: find the changed weights by a scan.
            buf = np.empty(rev.n_arcs, dtype=np.int64)
            m = k.scan_changes(rev.weight, rev.fwd, self._weight, buf)
            pos = buf[:m]
        if pos.size > FULL_SOLVE_FRACTION * rev.n_arcs:
            return None
        return pos

    def _lattice(self):
        """The implicit lattice's arguments of the kernels (``kfull = -1``: the CSR only)."""
        rev = self._rev
        return (self._kfull, rev.off, rev.st, self._ue)

    def _full(self, k) -> None:
        rev, g = self._rev, self._graph
        rev.weight[:] = self._weight[rev.fwd]
        self._ue[:] = self._u
        # implicit weights only if every weight is the cost rule's expression of the strengths
        ok = rev.k >= 2 and k.check_all(rev.ptr, rev.tail, rev.fwd, rev.fwd_move, rev.steps,
                                        rev.weight, self._ue, self._tf, self._hf)
        self._kfull = rev.k if ok else -1
        out = k.full_solve(rev.ptr, rev.tail, rev.weight, g.sink, g.source, STOP_RTOL,
                           self.D, self.succ, self._hkey, self._hnode, self._where, self._hsize,
                           *self._lattice(), self._tf, self._hf)
        self._hsize = int(out[1])
        self.stats = dict(mode="full", changed_arcs=rev.n_arcs, invalidated=g.n_nodes,
                          settled=int(out[0]), queued=self._hsize, n_nodes=g.n_nodes)

    def _incremental(self, k, pos) -> None:
        rev, g = self._rev, self._graph
        out = k.update(pos, rev.fwd_ptr, rev.fwd_tail, rev.fwd_head, rev.fwd_move, rev.steps,
                       self._weight, rev.ptr, rev.tail, rev.fwd, rev.weight, rev.pos_of_fwd,
                       self.D, self.succ, self._hkey, self._hnode, self._where, self._hsize,
                       g.source, STOP_RTOL, self._invalid, self._queue, self._stack,
                       *self._lattice(), self._ue.view(np.int64), self._u.view(np.int64),
                       self._u, self._tf, self._hf, self._cnt, g.sink)
        if not out[3]:
            self._kfull = -1       # a weight not of the strengths: the CSR until a full solve
        self._hsize = int(out[2])
        self.stats = dict(mode="incremental", changed_arcs=int(pos.size),
                          invalidated=int(out[0]), settled=int(out[1]), queued=self._hsize,
                          n_nodes=g.n_nodes)

    def _drain(self, k) -> int:
        """Empty the queue: every cost-to-go exact (not only the band's region)."""
        rev = self._rev
        out = k.propagate(rev.ptr, rev.tail, rev.weight, self.D, self.succ, self._hkey,
                          self._hnode, self._where, self._hsize, -1, 0.0, *self._lattice(),
                          self._tf, self._hf, self._graph.sink)
        self._hsize = int(out[1])
        return int(out[0])

    def _field(self, k, graph) -> ReverseField:
        nodes = self._path_buffer
        if nodes is None or nodes.size != graph.n_nodes:
            nodes = self._path_buffer = np.empty(graph.n_nodes, dtype=np.int64)
        m = k.read_path(self.succ, graph.source, graph.sink, nodes)
        cost = self.D[graph.source]
        if m < 0 or not np.isfinite(cost):
            raise RuntimeError("no path from the split point to a target "
                               "(costs overflowed to inf?)")
        return ReverseField(self.D, nodes[:m].copy(), self.exact_bound())

    # --- checks ---------------------------------------------------------------
    def cost_to_go(self) -> np.ndarray:
        """A copy of the whole cost-to-go field (node order, the sink last).

        The engine keeps exact values only up to the band's cost (see the module
        notes); this completes the rest first, which changes no band.
        """
        if self._hsize:
            self._drain(_kernels())
        return self.D.copy()

    def exact_bound(self) -> float:
        """Costs-to-go below this value are exact now; the others are upper bounds."""
        return float(self._hkey[0]) if self._hsize else np.inf

    def reference_cost_to_go(self) -> np.ndarray:
        """The cost-to-go field by scipy Dijkstra from the sink on the reversed CSR."""
        from scipy.sparse import csgraph

        rev = self._rev
        # a separate matrix: syncing the engine's own weight copy here would hide
        # changes that a later solve has to find
        w = np.ascontiguousarray(self._weight[rev.fwd])
        m = sp.csr_matrix((w, rev.tail, rev.ptr), shape=(rev.n_nodes, rev.n_nodes))
        if m.nnz != rev.n_arcs:
            raise RuntimeError("reversed CSR lost arcs (explicit zeros dropped?)")
        return csgraph.dijkstra(m, directed=True, indices=self._graph.sink)
