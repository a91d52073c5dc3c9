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
in reversed-CSR order, synchronised at the notified positions. A solve with no
notification since the previous one (first call, another graph, or weights
changed without telling) is safe: a new graph gets a full solve, and the same
graph is scanned for changed weights (a full solve if many changed).

The kernels are compiled with numba (the optional ``fast`` extra). Without
numba, :meth:`IncrementalEngine.unsupported` says so and the engine refuses to
run (:class:`~shearzone_graph.engines.EngineUnavailable`).
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp

from .base import Engine, ReverseField
from ..band_rule import TIE_RTOL
from ._numba import read_path as _k_read_path  # noqa: F401 (compiled by name in _kernels())

__all__ = ["IncrementalEngine", "ReversedGraph"]

#: Full solve instead of an incremental one when more than this fraction of
#: the arcs changed since the previous band.
FULL_SOLVE_FRACTION = 0.25

#: The propagation stops once the queue's smallest key exceeds
#: ``D[source] * (1 + STOP_RTOL)``: twice the band rule's tie tolerance.
STOP_RTOL = 2 * TIE_RTOL

#: After a refresh the boundary values are computed block by block of
#: ``2**BLOCK_BITS`` consecutive node numbers.
BLOCK_BITS = 9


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
        """D, succ, invalid mark, subtree queue, reversed ptr and the indexed heap (key, node,
        slot) per node; reversed tail, position map and weight copy per arc."""
        return (8 + idx + 1 + idx + idx + 8 + idx + idx) * nodes + (idx + idx + 8) * arcs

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
        self._graph = graph
        self._weight = graph.weight  # the graph's live weights (shared with its CSR)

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

    def _full(self, k) -> None:
        rev, g = self._rev, self._graph
        rev.weight[:] = self._weight[rev.fwd]
        out = k.full_solve(rev.ptr, rev.tail, rev.weight, g.sink, g.source, STOP_RTOL,
                           self.D, self.succ, self._hkey, self._hnode, self._where, self._hsize)
        self._hsize = int(out[1])
        self.stats = dict(mode="full", changed_arcs=rev.n_arcs, invalidated=g.n_nodes,
                          settled=int(out[0]), queued=self._hsize, n_nodes=g.n_nodes)

    def _incremental(self, k, pos) -> None:
        rev, g = self._rev, self._graph
        out = k.update(pos, rev.fwd_ptr, rev.fwd_tail, rev.fwd_head, self._weight,
                       rev.ptr, rev.tail, rev.weight, rev.pos_of_fwd,
                       self.D, self.succ, self._hkey, self._hnode, self._where, self._hsize,
                       g.source, STOP_RTOL, self._invalid, self._queue, self._stack)
        self._hsize = int(out[2])
        self.stats = dict(mode="incremental", changed_arcs=int(pos.size),
                          invalidated=int(out[0]), settled=int(out[1]), queued=self._hsize,
                          n_nodes=g.n_nodes)

    def _drain(self, k) -> int:
        """Empty the queue: every cost-to-go exact (not only the band's region)."""
        rev = self._rev
        out = k.propagate(rev.ptr, rev.tail, rev.weight, self.D, self.succ, self._hkey,
                          self._hnode, self._where, self._hsize, -1, 0.0)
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


# --- kernels: plain functions, compiled by _kernels() (numba is optional) ---------------
# Integer arguments between kernels are passed as int64 (node numbers are int32 in the arrays,
# counters int64, literals Literal[int]): one compiled signature per helper, not four.
# The queue is an indexed 4-ary heap: hkey[i], hnode[i] for slot i, where[x] the slot of
# node x (-1 if not queued), hkey[where[x]] == D[x]; children of slot i: 4i+1 .. 4i+4.
def _k_sift_up(hkey, hnode, where, i, key, node):
    while i > 0:
        parent = (i - 1) >> 2
        pk = hkey[parent]
        if pk <= key:
            break
        hkey[i] = pk
        pn = hnode[parent]
        hnode[i] = pn
        where[pn] = i
        i = parent
    hkey[i] = key
    hnode[i] = node
    where[node] = i


def _k_sift_down(hkey, hnode, where, size, i, key, node):
    while True:
        c = 4 * i + 1
        if c >= size:
            break
        best = c
        bk = hkey[c]
        end = c + 4 if c + 4 <= size else size
        for j in range(c + 1, end):
            if hkey[j] < bk:
                bk = hkey[j]
                best = j
        if bk >= key:
            break
        hkey[i] = bk
        bn = hnode[best]
        hnode[i] = bn
        where[bn] = i
        i = best
    hkey[i] = key
    hnode[i] = node
    where[node] = i


def _k_queue(hkey, hnode, where, size, node, key):
    """Queue ``node`` with ``key`` (its new value), or move it if queued; the new size."""
    i = where[node]
    if i < 0:
        _k_sift_up(hkey, hnode, where, np.int64(size), key, np.int64(node))
        return size + 1
    if key < hkey[i]:
        _k_sift_up(hkey, hnode, where, np.int64(i), key, np.int64(node))
    else:
        _k_sift_down(hkey, hnode, where, np.int64(size), np.int64(i), key, np.int64(node))
    return size


def _k_propagate(rptr, rtail, rw, D, succ, hkey, hnode, where, size, stop, rtol):
    """Dijkstra on the reversed graph from the queued nodes.

    Stops when the queue is empty or, if ``stop >= 0``, when its smallest key
    exceeds ``D[stop] * (1 + rtol)`` (the rest stays queued). Returns
    ``(settled, size)``.
    """
    settled = 0
    while size > 0:
        key = hkey[0]
        if stop >= 0 and key > D[stop] * (1.0 + rtol):
            break
        x = hnode[0]
        where[x] = -1
        size -= 1
        if size > 0:      # move the last entry down from the root
            _k_sift_down(hkey, hnode, where, np.int64(size), np.int64(0), hkey[size],
                         np.int64(hnode[size]))
        settled += 1
        for kk in range(rptr[x], rptr[x + 1]):
            y = rtail[kk]
            nd = rw[kk] + key
            if nd < D[y]:
                D[y] = nd
                succ[y] = x
                i = where[y]     # a decrease: the node moves up from its slot, or enters
                if i < 0:
                    _k_sift_up(hkey, hnode, where, np.int64(size), nd, np.int64(y))
                    size += 1
                else:
                    _k_sift_up(hkey, hnode, where, np.int64(i), nd, np.int64(y))
    out = np.empty(2, dtype=np.int64)
    out[0] = settled
    out[1] = size
    return out


def _k_full_solve(rptr, rtail, rw, sink, stop, rtol, D, succ, hkey, hnode, where, size):
    for i in range(size):
        where[hnode[i]] = -1
    D[:] = np.inf
    succ[:] = -1
    D[sink] = 0.0
    size = _k_queue(hkey, hnode, where, np.int64(0), np.int64(sink), 0.0)
    return _k_propagate(rptr, rtail, rw, D, succ, hkey, hnode, where, size, stop, rtol)


def _k_update(pos, fptr, ftail, fhead, w, rptr, rtail, rw, rpos, D, succ,
              hkey, hnode, where, size, stop, rtol, invalid, queue, stack):
    n_pos = pos.size
    # 0./1. copy the new weights into the reversed order, and classify with the old
    # values: roots of invalidated subtrees, decreases
    nq = 0
    decrease = np.empty(n_pos, dtype=np.int64)
    n_dec = 0
    for i in range(n_pos):
        p = pos[i]
        wp = w[p]
        rw[rpos[p]] = wp
        u = ftail[p]
        v = fhead[p]
        c = wp + D[v]
        if succ[u] == v and c > D[u]:
            if invalid[u] == 0:
                invalid[u] = 1
                queue[nq] = u
                nq += 1
        elif c < D[u]:
            decrease[n_dec] = p
            n_dec += 1
    # 2. the subtrees hanging from the roots (y -> x is a tree arc iff succ[y] == x),
    # depth first: a site's children are looked up right after it, while its neighbours'
    # arcs and pointers are still in cache (the set found does not depend on the order)
    top = 0
    for i in range(nq):
        stack[top] = queue[i]
        top += 1
    while top > 0:
        top -= 1
        x = stack[top]
        for kk in range(rptr[x], rptr[x + 1]):
            y = rtail[kk]
            if succ[y] == x and invalid[y] == 0:
                invalid[y] = 1
                queue[nq] = y
                nq += 1
                stack[top] = y
                top += 1
    # the boundary: each invalidated node's best arc into the valid region. The values
    # do not depend on the order (only valid nodes' values are read), so the nodes are
    # visited in blocks of 2**BLOCK_BITS consecutive node numbers (a counting sort of the
    # list): the arcs and values are then read block by block, not in the subtree's order.
    nb = (D.size >> BLOCK_BITS) + 1
    cnt = np.zeros(nb + 1, dtype=np.int64)
    for i in range(nq):
        cnt[(queue[i] >> BLOCK_BITS) + 1] += 1
    for b in range(nb):
        cnt[b + 1] += cnt[b]
    order = np.empty(nq, dtype=queue.dtype)
    for i in range(nq):
        x = queue[i]
        b = x >> BLOCK_BITS
        order[cnt[b]] = x
        cnt[b] += 1
    for i in range(nq):
        x = order[i]
        best = np.inf
        bz = -1
        for q in range(fptr[x], fptr[x + 1]):
            z = fhead[q]
            if invalid[z] == 0:
                c = w[q] + D[z]
                if c < best:
                    best = c
                    bz = z
        D[x] = best
        succ[x] = bz
        if bz >= 0 or where[x] >= 0:     # a queued node without a value sinks to the bottom
            size = _k_queue(hkey, hnode, where, size, np.int64(x), best)
    for i in range(nq):
        invalid[order[i]] = 0
    # 3. decreases, then propagate from every seed at once
    for i in range(n_dec):
        p = decrease[i]
        u = ftail[p]
        v = fhead[p]
        c = w[p] + D[v]
        if c < D[u]:
            D[u] = c
            succ[u] = v
            size = _k_queue(hkey, hnode, where, size, np.int64(u), c)
    res = _k_propagate(rptr, rtail, rw, D, succ, hkey, hnode, where, size, stop, rtol)
    out = np.empty(3, dtype=np.int64)
    out[0] = nq
    out[1] = res[0]
    out[2] = res[1]
    return out


def _k_scan_changes(rw, rfwd, w, buf):
    m = 0
    for kk in range(rw.size):
        p = rfwd[kk]
        if rw[kk] != w[p]:
            buf[m] = p
            m += 1
    return m


@functools.lru_cache(maxsize=None)
def _kernels():
    """Compile (once, cached on disk) and return the numba kernels.

    The queue is an indexed 4-ary heap holding each node at most once, so
    ``n_nodes`` slots always suffice.
    """
    import numba

    from ._numba import jit as _jit

    jit = _jit()
    g = globals()
    for name in ('_k_sift_up', '_k_sift_down', '_k_queue', '_k_propagate', '_k_full_solve',
                 '_k_update', '_k_scan_changes', '_k_read_path'):   # callees first
        if not hasattr(g[name], "py_func"):
            # module-level functions calling module-level dispatchers: cached on disk
            # (closures over other kernels were recompiled in every process)
            g[name] = jit(g[name])

    class K:
        pass

    k = K()
    for name in ('propagate', 'full_solve', 'update', 'scan_changes', 'read_path'):
        setattr(k, name, g["_k_" + name])
    k.numba_version = numba.__version__
    return k

