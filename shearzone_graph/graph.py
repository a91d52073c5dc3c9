"""The radial cut as a weighted directed graph.

One set of arcs ``(tail, head, step length)`` is derived from the scene and
turned into a scipy CSR matrix (for ``csgraph`` Dijkstra) and, on request, a
networkx ``DiGraph``. Targets (surface and axis) are absorbing: their only arc
leads, with weight 0, to a super-sink, so a band ends at the first target it
enters and the shortest path to the sink is the band.

Explicit zero weights are legitimate here (``u_max`` vanishes on the surface
and the axis). Many scipy.sparse operations silently drop stored zeros, so the
CSR is built from explicit ``(data, indices, indptr)`` arrays, its ``nnz`` is
checked against the arc count, and weights are only ever changed by writing
``.data`` in place.

Topology once, weights per field. The arcs depend only on the lattice (its
shape, the stencil and the path variant), never on the strengths, so they are
generated once, directly in CSR order (tails ascending, heads ascending within
a tail: a node's arcs are its moves sorted by node offset), and cached
(:func:`topology`, read-only arrays shared by every graph of that lattice). A
:class:`RadialCutGraph` then only computes its weights. Refreshing a band
rewrites the arcs touching the redrawn sites in one compiled pass (numba, the
``fast`` extra; numpy otherwise), with the same floating-point operations as
:func:`arc_weights`, so the weights are bit for bit the same either way.
"""

from __future__ import annotations

import copy
import functools
from typing import TYPE_CHECKING

import numpy as np
import scipy.sparse as sp

from .rules import cost_rule as _cost_rule
from .scene import Scene
from .strength import validate_strength
from ._jit import jit as _jit_decorator, numba_missing

if TYPE_CHECKING:  # pragma: no cover
    import networkx as nx

    from ._typing import ArrayLike

__all__ = ["RadialCutGraph", "arc_weights", "topology", "Topology"]


def arc_weights(cost_rule: str, u_tail, u_head, length) -> np.ndarray:
    """Arc weights under the cost rule named ``cost_rule`` (see :mod:`shearzone_graph.rules`)."""
    return _cost_rule(cost_rule).weights(u_tail, u_head, length)


def _readonly(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


class Topology:
    """The arcs of one lattice, in CSR order, without weights (shared, read-only).

    Build it with :func:`topology`, which caches it per lattice.

    Attributes
    ----------
    shape : tuple of int
        ``(R_max + 1, H + 1)``.
    n_sites, n_nodes, sink, n_arcs : int
        Sites, nodes (sites plus the super-sink), the sink's number, arcs.
    indptr : ndarray, shape ``(n_nodes + 1,)``
        CSR row pointers (int32 while the arc count allows, else int64).
    head, tail : ndarray, shape ``(n_arcs,)``
        Head and tail node of each arc, in CSR order (same index dtype).
    move : ndarray of int8, shape ``(n_arcs,)``
        Index of each arc's move in :attr:`steps`; sink arcs have the last index.
    steps : ndarray of float64
        Step length of each move (``sqrt(dr^2 + dh^2)``), then 0 for sink arcs.
    """

    def __init__(self, shape, moves: np.ndarray):
        n_r, n_h = (int(x) for x in shape)
        self.shape = (n_r, n_h)
        self.n_sites = n_r * n_h
        self.sink = self.n_sites
        self.n_nodes = self.n_sites + 1
        moves = np.asarray(moves, dtype=np.int64).reshape(-1, 2)
        offset = moves[:, 0] * n_h + moves[:, 1]
        # Within a tail, heads ascend with the node offset of the move; two moves
        # with one offset (possible only for H < 4) are never both on the lattice.
        order = np.argsort(offset, kind="stable")
        moves = moves[order]
        self.moves = _readonly(moves)
        #: node offset of each move (ascending, the order of a site's arcs)
        self.offsets = _readonly(offset[order])
        k = len(moves)
        self.steps = _readonly(np.append(np.sqrt((moves ** 2).sum(axis=1).astype(np.float64)),
                                         0.0))
        targets = np.zeros((n_r, n_h), dtype=bool)
        targets[0, :] = True
        targets[:, -1] = True
        r = np.arange(n_r)[:, None]
        h = np.arange(n_h)[None, :]
        # ok[v, j]: arc from site v by move j (live tails only); column k: the sink arc
        ok = np.zeros((n_r, n_h, k + 1), dtype=bool)
        for j, (dr, dh) in enumerate(moves):
            ok[..., j] = ((r + dr >= 0) & (r + dr < n_r) & (h + dh >= 0) & (h + dh < n_h)
                          & ~targets)
        ok[..., k] = targets
        ok = ok.reshape(self.n_sites, k + 1)
        counts = ok.sum(axis=1)
        n_arcs = int(counts.sum())
        self.n_arcs = n_arcs
        idx = np.int32 if n_arcs < 2**31 - 1 and self.n_nodes < 2**31 - 1 else np.int64
        self.idx = idx
        indptr = np.zeros(self.n_nodes + 1, dtype=idx)
        np.cumsum(counts, out=indptr[1 : self.n_sites + 1])
        indptr[-1] = indptr[-2]
        # C order of ok (node-major, move-minor) is CSR order: no sort of the arcs
        flat = np.flatnonzero(ok.ravel())
        del ok
        tail = (flat // (k + 1)).astype(idx)
        move = (flat % (k + 1)).astype(np.int8)
        del flat
        off_ext = np.append(offset[order], 0)
        head = tail + off_ext[move].astype(idx)
        sink_arc = move == k
        head[sink_arc] = self.sink
        self.indptr = _readonly(indptr)
        self.tail = _readonly(tail)
        self.head = _readonly(head)
        self.move = _readonly(move)
        self.is_sink_arc = _readonly(sink_arc)
        # targets as a node mask (the sink is not one), for the band rule's final step
        self.is_target = _readonly(np.append(targets.ravel(), False))
        self._in = None

    @property
    def nbytes(self) -> int:
        """Bytes held by the arrays built so far."""
        n = sum(a.nbytes for a in (self.indptr, self.tail, self.head, self.move, self.is_sink_arc))
        if self._in is not None:
            n += sum(a.nbytes for a in self._in)
        return n

    def in_arcs(self) -> tuple[np.ndarray, np.ndarray]:
        """``(in_pos, in_ptr)``: CSR positions of the arcs into each node, by node.

        The arcs into node ``x`` are ``in_pos[in_ptr[x]:in_ptr[x + 1]]``, in
        ascending CSR position (built on first use, then cached).
        """
        if self._in is None:
            in_pos = np.argsort(self.head, kind="stable").astype(self.idx)
            in_ptr = np.zeros(self.n_nodes + 1, dtype=self.idx)
            np.cumsum(np.bincount(self.head, minlength=self.n_nodes), out=in_ptr[1:])
            self._in = (_readonly(in_pos), _readonly(in_ptr))
        return self._in


@functools.lru_cache(maxsize=2)
def _topology(shape, moves) -> Topology:
    return Topology(shape, np.array(moves, dtype=np.int64))


def topology(scene: Scene) -> Topology:
    """The arcs of ``scene``'s lattice, built once and cached (the two latest lattices).

    Scenes that differ only in disorder, cost rule or refresh rule share one
    topology.

    Examples
    --------
    >>> a = Scene(split_radius=5, fill_height=3, disorder=0.2)
    >>> topology(a) is topology(a.replace(disorder=0.9, cost_rule="arrival"))
    True
    """
    return _topology(tuple(scene.shape), tuple(map(tuple, scene.moves.tolist())))


def numba_available() -> bool:
    """Whether the compiled kernels can be used (numba importable)."""
    return numba_missing() is None


class RadialCutGraph:
    """Arcs of a scene, with a CSR matrix whose weights follow a strength field.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    strength : array_like, shape ``scene.shape``
        Site strengths ``u[r, h]`` (validated: finite, >= 0).
    compiled : bool or None
        Use the numba kernels for weights and updates (None: when numba is
        installed). The weights are the same either way.

    Attributes
    ----------
    tail, head, length : ndarray
        Arc arrays in CSR order (sorted by tail, then head). The last arc of
        each target leads to the super-sink and has length 0. ``tail`` and
        ``head`` are the shared read-only arrays of the scene's
        :func:`topology`; ``length`` is computed on access.
    csr : scipy.sparse.csr_matrix
        ``(n_nodes, n_nodes)`` with ``n_nodes = scene.n_sites + 1``; its
        ``.data`` is the weight array, shared with :attr:`weight`.
    source, sink : int
        Node numbers of the split point and the super-sink.

    Examples
    --------
    >>> from shearzone_graph import Scene, strength_field
    >>> s = Scene(split_radius=3, fill_height=2, disorder=1.0, paths="directed")
    >>> g = RadialCutGraph(s, strength_field(s))
    >>> g.n_arcs == g.csr.nnz
    True
    """

    def __init__(self, scene: Scene, strength: ArrayLike, compiled: bool | None = None):
        self.scene = scene
        topo = topology(scene)
        self.topology = topo
        self.n_sites, self.sink, self.n_nodes = topo.n_sites, topo.sink, topo.n_nodes
        self.source = int(scene.node(*scene.source))
        self.n_arcs = topo.n_arcs
        self.indptr, self.tail, self.head = topo.indptr, topo.tail, topo.head
        self.is_sink_arc, self.is_target = topo.is_sink_arc, topo.is_target
        self._rule = _cost_rule(scene.cost_rule)
        self._k = _kernels() if (numba_available() if compiled is None else compiled) else None
        self._mark = None       # redrawn-site marks of the compiled update
        self._nx = None
        u = validate_strength(scene, strength)
        # one copy of the field: the sites' strengths, then the sink's (0); ``strength``
        # is a view of it, so the caller's array is never written
        self._u_ext = np.empty(self.n_sites + 1)
        self._u_ext[:-1] = u.reshape(-1)
        self._u_ext[-1] = 0.0
        self.strength = self._u_ext[:-1].reshape(scene.shape)
        self.weight = np.empty(self.n_arcs)
        self._all_weights()
        # csr_matrix((data, indices, indptr)) keeps explicit zeros and does not
        # copy ``data`` when dtypes match: self.weight *is* the matrix data.
        self.csr = sp.csr_matrix((self.weight, self.head, self.indptr),
                                 shape=(self.n_nodes, self.n_nodes), copy=False)
        if self.csr.nnz != self.n_arcs or not np.shares_memory(self.csr.data, self.weight):
            raise RuntimeError(
                f"CSR lost arcs: nnz={self.csr.nnz}, expected {self.n_arcs} (explicit zeros dropped?)")

    def __deepcopy__(self, memo) -> "RadialCutGraph":
        """A graph of its own, sharing nothing that changes: ``strength`` a view of its own
        strengths, ``weight`` its CSR's data (a plain deep copy would part them); the
        read-only topology, the scene and the compiled kernels are shared."""
        new = copy.copy(self)
        memo[id(self)] = new
        new._u_ext = self._u_ext.copy()
        new.strength = new._u_ext[:-1].reshape(self.scene.shape)
        new.weight = self.weight.copy()
        new.csr = sp.csr_matrix((new.weight, self.head, self.indptr),
                                shape=(self.n_nodes, self.n_nodes), copy=False)
        new._mark = None if self._mark is None else self._mark.copy()
        new._nx = None      # rebuilt on demand
        # what else refers to these arrays (an engine's view of the live weights) follows
        memo[id(self._u_ext)], memo[id(self.weight)] = new._u_ext, new.weight
        memo[id(self.strength)], memo[id(self.csr)] = new.strength, new.csr
        return new

    @property
    def in_pos(self) -> np.ndarray:
        """CSR positions of the arcs into each node, node by node (see :attr:`in_ptr`)."""
        return self.topology.in_arcs()[0]

    @property
    def in_ptr(self) -> np.ndarray:
        """The arcs into node ``x`` are ``in_pos[in_ptr[x]:in_ptr[x + 1]]`` (ascending)."""
        return self.topology.in_arcs()[1]

    @property
    def length(self) -> np.ndarray:
        """Step length of every arc (0 for sink arcs), in CSR order."""
        return self.topology.steps[self.topology.move]

    def _all_weights(self) -> None:
        t, r = self.topology, self._rule
        if self._k is not None:
            self._k.all_weights(t.indptr, t.head, t.move, t.steps, self._u_ext,
                                r.tail_factor, r.head_factor, self.weight)
        else:
            u = self._u_ext
            self.weight[:] = r.weights(u[t.tail], u[t.head], t.steps[t.move])

    # --- updates -----------------------------------------------------------
    def arcs_touching(self, nodes: ArrayLike) -> np.ndarray:
        """CSR positions of all arcs with tail or head in ``nodes`` (may repeat).

        Parameters
        ----------
        nodes : array_like of int
            Flat node numbers.

        Returns
        -------
        ndarray of int64
            The out-arcs of each node in turn, then the in-arcs of each node in turn.
        """
        nodes = np.asarray(nodes, dtype=np.int64).ravel()
        in_pos, in_ptr = self.topology.in_arcs()
        out = _ranges(self.indptr, nodes)
        inn = in_pos[_ranges(in_ptr, nodes)].astype(np.int64)
        return np.concatenate([out, inn])

    def update(self, sites_or_nodes: ArrayLike, values: ArrayLike) -> np.ndarray:
        """Set strengths at some sites and rewrite only the arcs touching them, in place.

        ``O(number of sites)``: the arcs are found through the topology's CSR
        and its in-arc index.

        Parameters
        ----------
        sites_or_nodes : array_like
            Flat node numbers (distinct), or an ``(k, 2)`` array of ``(r, h)`` sites.
        values : array_like
            New strengths (finite, >= 0), one per site.

        Returns
        -------
        ndarray of int64
            The CSR positions that were rewritten: the out-arcs of each node in turn,
            then the in-arcs from sites not redrawn (each arc once unless a node repeats).
        """
        nodes = np.asarray(sites_or_nodes)
        if nodes.ndim == 2:
            nodes = self.scene.node(nodes[:, 0], nodes[:, 1])
        nodes = nodes.astype(np.int64).ravel()
        values = np.asarray(values, dtype=np.float64).ravel()
        if values.shape != nodes.shape:
            raise ValueError(f"values must match sites: {values.shape} vs {nodes.shape}")
        # min >= 0 and max < inf: every value finite and >= 0 (a NaN fails the first)
        if values.size and not (values.min() >= 0 and values.max() < np.inf):
            bad = values[~(np.isfinite(values) & (values >= 0))][0]
            raise ValueError(f"strength must be finite and >= 0, got {bad!r}")
        if nodes.size and (nodes.min() < 0 or nodes.max() >= self.n_sites):
            raise ValueError(f"site numbers must be in [0, {self.n_sites}), got "
                             f"{nodes.min() if nodes.min() < 0 else nodes.max()}")
        self._u_ext[nodes] = values      # ``strength`` is a view of it
        t, r = self.topology, self._rule
        in_pos, in_ptr = t.in_arcs()
        if self._k is not None:
            if self._mark is None:
                self._mark = np.zeros(self.n_nodes, dtype=np.uint8)
            pos = self._k.update(nodes, t.indptr, t.head, t.tail, t.move, t.steps, in_pos,
                                 in_ptr, t.offsets, self._u_ext, r.tail_factor, r.head_factor, self.weight,
                                 self._mark)
        else:
            in_arcs = in_pos[_ranges(in_ptr, nodes)].astype(np.int64)
            redrawn = np.zeros(self.n_nodes, dtype=bool)
            redrawn[nodes] = True
            pos = np.concatenate([_ranges(self.indptr, nodes), in_arcs[~redrawn[t.tail[in_arcs]]]])
            u = self._u_ext
            self.weight[pos] = r.weights(u[t.tail[pos]], u[t.head[pos]], t.steps[t.move[pos]])
        if self._nx is not None:
            G = self._nx
            for p in np.unique(pos):
                G.edges[self._label(self.tail[p]), self._label(self.head[p])]["weight"] = \
                    float(self.weight[p])
        return pos

    def set_strength(self, strength: ArrayLike) -> None:
        """Replace the whole field (validated) and rewrite every weight in place.

        Parameters
        ----------
        strength : array_like, shape ``scene.shape``
            Site strengths ``u[r, h]``.
        """
        u = validate_strength(self.scene, strength)
        self.strength[...] = u
        self._u_ext[:-1] = u.ravel()
        self._all_weights()
        if self._nx is not None:
            self._nx = None  # rebuilt lazily: cheaper than a full edge loop now

    # --- networkx view -----------------------------------------------------
    def _label(self, node):
        node = int(node)
        if node == self.sink:
            return "sink"
        r, h = divmod(node, self.scene.fill_height + 1)
        return (r, h)

    def to_networkx(self) -> nx.DiGraph:
        """The same arcs as a networkx ``DiGraph`` (kept in sync by :meth:`update`).

        Returns
        -------
        networkx.DiGraph
            Nodes are ``(r, h)`` tuples plus ``"sink"``; every edge carries an
            explicit ``weight`` (networkx would silently read a missing key as 1).
        """
        if self._nx is None:
            import networkx as nx

            G = nx.DiGraph()
            labels = [self._label(n) for n in range(self.n_nodes)]
            G.add_nodes_from(labels)
            G.add_weighted_edges_from(
                (labels[t], labels[h], float(w))
                for t, h, w in zip(self.tail.tolist(), self.head.tolist(), self.weight.tolist()))
            if G.number_of_edges() != self.n_arcs:
                raise RuntimeError("networkx graph lost arcs")
            self._nx = G
        return self._nx


def _ranges(ptr: np.ndarray, nodes: np.ndarray) -> np.ndarray:
    """Concatenate ``arange(ptr[n], ptr[n+1])`` over ``nodes`` without a Python loop."""
    starts = ptr[nodes].astype(np.int64)
    counts = ptr[nodes + 1].astype(np.int64) - starts
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offs = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    return offs + np.arange(total)


# --- kernels: plain functions, compiled by _kernels() (numba is optional) ---------------
def _k_weight(tf, hf, ut, uh, dl):
    if tf == 0.0:
        return uh * dl
    return (tf * ut + hf * uh) * dl


def _k_all_weights(indptr, head, move, steps, u, tf, hf, w):
    n = indptr.size - 1
    for v in range(n):
        uv = u[v]
        for q in range(indptr[v], indptr[v + 1]):
            w[q] = _k_weight(tf, hf, uv, u[head[q]], steps[move[q]])


def _k_update(nodes, indptr, head, tail, move, steps, in_pos, in_ptr, off, u, tf, hf, w, mark):
    # an arc between two redrawn sites is one of the first site's out-arcs: listed
    # (and computed) once, so the positions repeat only for repeated nodes
    # room for every out- and in-arc (no counting pass over the in-arcs' tails; the
    # positions returned are the first m). A site with all K moves (K arcs out, or K in)
    # has its arcs at fixed offsets: the m-th out-arc leads to v + off[m], and the arc
    # from v - off[m] is that tail's m-th arc when the tail has all K moves too.
    kk_ = off.size
    total = 0
    for i in range(nodes.size):
        v = nodes[i]
        mark[v] = 1
        total += indptr[v + 1] - indptr[v] + in_ptr[v + 1] - in_ptr[v]
    pos = np.empty(total, dtype=np.int64)
    m = 0
    for i in range(nodes.size):          # out-arcs, node by node
        v = nodes[i]
        uv = u[v]
        q0 = indptr[v]
        if indptr[v + 1] - q0 == kk_ and kk_ > 1:
            for j in range(kk_):
                w[q0 + j] = _k_weight(tf, hf, uv, u[v + off[j]], steps[j])
                pos[m] = q0 + j
                m += 1
        else:
            for q in range(q0, indptr[v + 1]):
                w[q] = _k_weight(tf, hf, uv, u[head[q]], steps[move[q]])
                pos[m] = q
                m += 1
    for i in range(nodes.size):          # then in-arcs from sites not redrawn
        v = nodes[i]
        uv = u[v]
        k0 = in_ptr[v]
        if in_ptr[v + 1] - k0 == kk_ and kk_ > 1:
            for j in range(kk_):         # tails ascending: moves by descending offset
                mj = kk_ - 1 - j
                y = v - off[mj]
                if mark[y] == 0:
                    q = indptr[y] + mj if indptr[y + 1] - indptr[y] == kk_ else in_pos[k0 + j]
                    w[q] = _k_weight(tf, hf, u[y], uv, steps[mj])
                    pos[m] = q
                    m += 1
        else:
            for k in range(k0, in_ptr[v + 1]):
                q = in_pos[k]
                if mark[tail[q]] == 0:
                    w[q] = _k_weight(tf, hf, u[tail[q]], uv, steps[move[q]])
                    pos[m] = q
                    m += 1
    for i in range(nodes.size):
        mark[nodes[i]] = 0
    return pos[:m]


@functools.lru_cache(maxsize=None)
def _kernels():
    """Compile (once, cached on disk) the weight kernels.

    Each weight is ``(tf * u_tail + hf * u_head) * dl`` (``u_head * dl`` when
    ``tf == 0``), the expression of :meth:`shearzone_graph.rules.CostRule.weights`,
    in the same order of operations, so numpy and numba agree to the bit.
    """
    jit = _jit_decorator()
    g = globals()
    for name in ('_k_weight', '_k_all_weights', '_k_update'):   # callees first
        if not hasattr(g[name], "py_func"):
            # module-level functions calling module-level dispatchers: cached on disk
            # (closures over other kernels were recompiled in every process)
            g[name] = jit(g[name])

    class K:
        pass

    k = K()
    for name in ('weight', 'all_weights', 'update'):
        setattr(k, name, g["_k_" + name])
    return k
