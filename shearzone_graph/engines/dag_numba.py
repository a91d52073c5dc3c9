"""``dag-numba``: compiled topological sweeps over a directed scene's CSR, updated per band.

A one-shot solve is one forward sweep (columns by decreasing ``r``, each by
increasing ``h``: a topological order of the directed lattice) relaxing each
arc once: the costs from the split point.

In the band loop the dynamics tells the engine which arcs the refresh
rewrote (:meth:`NumbaDagEngine.notify`). Forward costs would all change
whenever the split point's own arcs are redrawn, so the loop keeps the costs
*to the targets* instead (one backward sweep, the reverse order, on the first
notified solve), with each site's cheapest successor. After a refresh only
the sites whose cost-to-go can change are recomputed, in reverse sweep
order:

* the tails of the rewritten arcs are queued;
* a queued site's cost-to-go is recomputed as the minimum of ``w + D[head]``
  over its out-arcs (what the backward sweep gives it: a minimum does not
  depend on the order of the candidates, so the costs are the sweep's bit for
  bit), and its successor with it;
* when the cost changed, the site's predecessors are queued.

Sites leave the queue in reverse sweep order (a heap of sweep ranks), so every
successor is final when a site is recomputed. The work is proportional to the
sites whose cost changed and their neighbours, not to the lattice. Either
field goes through the one band rule (:mod:`shearzone_graph.band_rule`),
so the band is the same, site for site and bit for bit. Without a
notification since the previous solve (first call, another graph, or weights
changed without telling), the solve is a full forward sweep.
"""

from __future__ import annotations

import functools

import numpy as np

from .base import Engine, ForwardField, ReverseField
from ._numba import read_path as _k_read_path  # noqa: F401 (compiled by name in _kernels())

__all__ = ["NumbaDagEngine"]

#: A full sweep instead of an update when more than this fraction of the arcs changed.
FULL_SWEEP_FRACTION = 0.25


class NumbaDagEngine(Engine):
    """Columns by decreasing ``r``, each by increasing ``h``: a topological order of the
    directed lattice; one pass relaxing each arc once gives the forward costs. In the band
    loop the costs to the targets are kept and, after a refresh, only the sites upstream
    of the rewritten arcs whose costs change are recomputed (see the module notes).

    Parameters
    ----------
    incremental : bool
        Update the costs after a notified refresh (default); if false, every solve is
        a full sweep.

    Attributes
    ----------
    stats : dict
        What the last solve did: ``mode`` (``"forward"``, ``"backward"`` (a full
        backward sweep) or ``"incremental"``), ``changed_arcs``, ``recomputed``
        (sites whose cost was recomputed) and ``n_nodes``.
    """

    name = "dag-numba"
    paths = ("directed",)
    requires = ("numba",)
    speed_rank = {"directed": 0}
    reverse = True

    @classmethod
    def memory(cls, scene, nodes, arcs, idx):
        """One cost array; in the band loop the costs to the targets, successors, queue
        flags, its heap and the path."""
        return (8 + 8 + 8 + idx + 1 + 8 + 8) * nodes

    def __init__(self, incremental: bool = True):
        super().__init__()
        self.incremental = incremental
        self._scene = None
        self._graph = None
        self._weight = None
        self._pending: list = []
        self._notified = False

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
        self._graph = None
        self._rev = None                # the loop's state, on the first notified solve

    def notify(self, positions) -> None:
        """Remember the rewritten CSR positions for the next solve (see the module notes).

        Parameters
        ----------
        positions : ndarray of int
            CSR positions rewritten by :meth:`RadialCutGraph.update` (may repeat).
        """
        self._pending.append(np.asarray(positions, dtype=np.int64).ravel())
        self._notified = True

    def compute(self, graph) -> ForwardField:
        """Forward costs from the split point (see the class notes).

        Parameters
        ----------
        graph : RadialCutGraph
            A directed scene's graph.

        Returns
        -------
        ForwardField
        """
        scene = graph.scene
        if self._scene != scene or self._n_arcs != graph.n_arcs:
            self._prepare(graph)
        loop = (self.incremental and self._notified and graph is self._graph
                and graph.weight is self._weight)
        pos = None
        if loop and self._rev is not None and self._rev[-1]:
            pos = self._pending[0] if len(self._pending) == 1 else np.concatenate(self._pending)
            if pos.size > FULL_SWEEP_FRACTION * graph.n_arcs:
                pos = None
            elif pos.size and (pos.min() < 0 or pos.max() >= graph.n_arcs):
                self._graph = None
                self._rev[-1] = False
                self._pending.clear()
                self._notified = False
                raise ValueError("notified positions out of range of the graph's arcs")
        self._pending.clear()
        self._notified = False
        self._graph = graph
        self._weight = graph.weight
        k = _kernels()
        rs, nh = scene.split_radius, scene.fill_height + 1
        if not loop:
            if self._rev is not None:
                self._rev[-1] = False
            k.sweep(rs, nh, graph.source, self._ptr, self._head, graph.weight, self._D)
            self.stats = dict(mode="forward", changed_arcs=graph.n_arcs,
                              recomputed=graph.n_nodes, n_nodes=graph.n_nodes)
            return ForwardField(self._D)
        if self._rev is None:
            in_pos, in_ptr = graph.topology.in_arcs()
            idx = self._ptr.dtype
            self._rev = [in_ptr.astype(idx, copy=False), in_pos.astype(idx, copy=False),
                         graph.tail.astype(idx, copy=False), np.empty(graph.n_nodes),
                         np.empty(graph.n_nodes, dtype=idx),
                         np.zeros(graph.n_nodes, dtype=np.uint8),
                         np.empty(graph.n_nodes, dtype=np.int64),
                         np.empty(graph.n_nodes, dtype=np.int64), False]
        in_ptr, in_pos, tail, R, succ, queued, heap, nodes, _ = self._rev
        if pos is None:
            k.backward(rs, nh, graph.sink, self._ptr, self._head, graph.weight, R, succ)
            self._rev[-1] = True
            self.stats = dict(mode="backward", changed_arcs=graph.n_arcs,
                              recomputed=graph.n_nodes, n_nodes=graph.n_nodes)
        else:
            n = k.update(pos, rs, nh, graph.sink, self._ptr, self._head, in_ptr, in_pos, tail,
                         graph.weight, R, succ, queued, heap)
            self.stats = dict(mode="incremental", changed_arcs=int(pos.size),
                              recomputed=int(n), n_nodes=graph.n_nodes)
        m = k.read_path(succ, graph.source, graph.sink, nodes)
        if m < 0 or not np.isfinite(R[graph.source]):
            self._rev[-1] = False
            raise RuntimeError("no path from the split point to a target "
                               "(costs overflowed to inf?)")
        return ReverseField(R, nodes[:m].copy())


# --- kernels: plain functions, compiled by _kernels() (numba is optional) ---------------
def _k_sweep(rs, nh, source, ptr, head, w, D):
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


def _k_push(heap, size, key):
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        if heap[parent] <= key:
            break
        heap[i] = heap[parent]
        i = parent
    heap[i] = key
    return size + 1


def _k_pop(heap, size):
    top = heap[0]
    size -= 1
    if size > 0:
        last = heap[size]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= size:
                break
            if c + 1 < size and heap[c + 1] < heap[c]:
                c += 1
            if heap[c] >= last:
                break
            heap[i] = heap[c]
            i = c
        heap[i] = last
    return top, size


def _k_best_out(v, ptr, head, w, R):
    best = np.inf
    bz = -1
    for q in range(ptr[v], ptr[v + 1]):
        c = w[q] + R[head[q]]
        if c < best:
            best = c
            bz = head[q]
    return best, bz


def _k_backward(rs, nh, sink, ptr, head, w, R, succ):
    """Costs to the targets in reverse sweep order, and each site's cheapest successor."""
    R[sink] = 0.0
    succ[sink] = -1
    for r in range(rs + 1):
        base = r * nh
        for h in range(nh - 1, -1, -1):
            v = base + h
            R[v], succ[v] = _k_best_out(v, ptr, head, w, R)


def _k_update(pos, rs, nh, sink, ptr, head, in_ptr, in_pos, tail, w, R, succ, queued, heap):
    # sweep rank of site r * nh + h is (rs - r) nh + h; the heap holds negated ranks
    # (reverse sweep order first), and the sink never changes
    size = np.int64(0)      # int64 from the start: one signature of _k_push and _k_pop
    for i in range(pos.size):
        x = tail[pos[i]]
        if x != sink and queued[x] == 0:
            queued[x] = 1
            size = _k_push(heap, size, -((rs - x // nh) * nh + x % nh))
    recomputed = 0
    while size > 0:
        key, size = _k_pop(heap, size)
        rank = -key
        x = (rs - rank // nh) * nh + rank % nh
        queued[x] = 0
        recomputed += 1
        best, bz = _k_best_out(x, ptr, head, w, R)
        succ[x] = bz
        if best != R[x]:
            R[x] = best
            for k in range(in_ptr[x], in_ptr[x + 1]):
                y = tail[in_pos[k]]
                if queued[y] == 0:
                    queued[y] = 1
                    size = _k_push(heap, size, -((rs - y // nh) * nh + y % nh))
    return recomputed


@functools.lru_cache(maxsize=None)
def _kernels():
    from ._numba import jit

    j = jit()
    g = globals()
    for name in ('_k_sweep', '_k_push', '_k_pop', '_k_best_out', '_k_backward', '_k_update', '_k_read_path'):   # callees first
        if not hasattr(g[name], "py_func"):
            # module-level functions calling module-level dispatchers: cached on disk
            # (closures over other kernels were recompiled in every process)
            g[name] = j(g[name])

    class K:
        pass

    k = K()
    for name in ('sweep', 'push', 'pop', 'best_out', 'backward', 'update', 'read_path'):
        setattr(k, name, g["_k_" + name])
    return k
