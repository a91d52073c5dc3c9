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
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .rules import cost_rule as _cost_rule
from .scene import Scene
from .strength import validate_strength

__all__ = ["RadialCutGraph", "arc_weights"]


def arc_weights(cost_rule: str, u_tail, u_head, length) -> np.ndarray:
    """Arc weights under the cost rule named ``cost_rule`` (see :mod:`shearzone_graph.rules`)."""
    return _cost_rule(cost_rule).weights(u_tail, u_head, length)


class RadialCutGraph:
    """Arcs of a scene, with a CSR matrix whose weights follow a strength field.

    Parameters
    ----------
    scene : Scene
    strength : array_like, shape ``scene.shape``
        Site strengths ``u[r, h]`` (validated: finite, >= 0).

    Attributes
    ----------
    tail, head, length : ndarray
        Arc arrays in CSR order (sorted by tail). The last ``n_targets`` arcs
        lead from each target to the super-sink and have length 0.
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

    def __init__(self, scene: Scene, strength):
        self.scene = scene
        n_r, n_h = scene.shape
        self.n_sites = n_r * n_h
        self.sink = self.n_sites
        self.n_nodes = self.n_sites + 1
        self.source = int(scene.node(*scene.source))
        targets = scene.target_mask().ravel()
        r = np.repeat(np.arange(n_r), n_h)
        h = np.tile(np.arange(n_h), n_r)
        moves = scene.moves
        steps = np.sqrt((moves ** 2).sum(axis=1).astype(np.float64))
        tails, heads, lengths = [], [], []
        live = ~targets
        for (dr, dh), dl in zip(moves, steps):
            r2, h2 = r + dr, h + dh
            ok = live & (r2 >= 0) & (r2 < n_r) & (h2 >= 0) & (h2 < n_h)
            t = np.flatnonzero(ok)
            tails.append(t)
            heads.append(r2[ok] * n_h + h2[ok])
            lengths.append(np.full(t.size, dl))
        t = np.flatnonzero(targets)
        tails.append(t)
        heads.append(np.full(t.size, self.sink))
        lengths.append(np.zeros(t.size))
        tail = np.concatenate(tails)
        head = np.concatenate(heads)
        length = np.concatenate(lengths)
        order = np.lexsort((head, tail))
        self.tail = tail[order]
        self.head = head[order]
        self.length = length[order]
        self.n_arcs = self.tail.size
        self.is_sink_arc = self.head == self.sink
        indptr = np.zeros(self.n_nodes + 1, dtype=np.int64)
        np.cumsum(np.bincount(self.tail, minlength=self.n_nodes), out=indptr[1:])
        self.indptr = indptr
        # Arc positions by head, to find in-arcs of changed sites quickly.
        by_head = np.argsort(self.head, kind="stable")
        in_ptr = np.zeros(self.n_nodes + 1, dtype=np.int64)
        np.cumsum(np.bincount(self.head, minlength=self.n_nodes), out=in_ptr[1:])
        self.in_pos, self.in_ptr = by_head, in_ptr
        # targets as a node mask (the sink is not one), for the band rule's final step
        self.is_target = np.append(targets, False)
        self._nx = None
        self.strength = validate_strength(scene, strength).copy()
        self._u_ext = np.append(self.strength.ravel(), 0.0)  # the sink's strength is 0
        self.weight = arc_weights(scene.cost_rule, self._u_ext[self.tail],
                                  self._u_ext[self.head], self.length)
        idx_dtype = np.int32 if self.n_nodes < 2**31 - 1 else np.int64
        # csr_matrix((data, indices, indptr)) keeps explicit zeros and does not
        # copy ``data`` when dtypes match: self.weight *is* the matrix data.
        self.csr = sp.csr_matrix(
            (self.weight, self.head.astype(idx_dtype), indptr.astype(idx_dtype)),
            shape=(self.n_nodes, self.n_nodes))
        if self.csr.nnz != self.n_arcs or not np.shares_memory(self.csr.data, self.weight):
            raise RuntimeError(
                f"CSR lost arcs: nnz={self.csr.nnz}, expected {self.n_arcs} (explicit zeros dropped?)")

    # --- updates -----------------------------------------------------------
    def arcs_touching(self, nodes) -> np.ndarray:
        """CSR positions of all arcs with tail or head in ``nodes`` (may repeat)."""
        nodes = np.asarray(nodes, dtype=np.int64).ravel()
        out = _ranges(self.indptr, nodes)
        inn = self.in_pos[_ranges(self.in_ptr, nodes)]
        return np.concatenate([out, inn])

    def update(self, sites_or_nodes, values) -> np.ndarray:
        """Set strengths at some sites and rewrite only the arcs touching them, in place.

        Parameters
        ----------
        sites_or_nodes : array_like
            Flat node numbers, or an ``(k, 2)`` array of ``(r, h)`` sites.
        values : array_like
            New strengths (finite, >= 0), one per site.

        Returns
        -------
        ndarray
            The CSR positions that were rewritten.
        """
        nodes = np.asarray(sites_or_nodes)
        if nodes.ndim == 2:
            nodes = self.scene.node(nodes[:, 0], nodes[:, 1])
        nodes = nodes.astype(np.int64).ravel()
        values = np.asarray(values, dtype=np.float64).ravel()
        if values.shape != nodes.shape:
            raise ValueError(f"values must match sites: {values.shape} vs {nodes.shape}")
        if not np.all(np.isfinite(values)) or np.any(values < 0):
            bad = values[~(np.isfinite(values) & (values >= 0))][0]
            raise ValueError(f"strength must be finite and >= 0, got {bad!r}")
        flat = self.strength.reshape(-1)
        flat[nodes] = values
        self._u_ext[nodes] = values
        pos = self.arcs_touching(nodes)
        self.weight[pos] = arc_weights(self.scene.cost_rule, self._u_ext[self.tail[pos]],
                                       self._u_ext[self.head[pos]], self.length[pos])
        if self._nx is not None:
            G = self._nx
            for p in np.unique(pos):
                G.edges[self._label(self.tail[p]), self._label(self.head[p])]["weight"] = \
                    float(self.weight[p])
        return pos

    def set_strength(self, strength) -> None:
        """Replace the whole field (validated) and rewrite every weight in place."""
        u = validate_strength(self.scene, strength)
        self.strength[...] = u
        self._u_ext[:-1] = u.ravel()
        self.weight[:] = arc_weights(self.scene.cost_rule, self._u_ext[self.tail],
                                     self._u_ext[self.head], self.length)
        if self._nx is not None:
            self._nx = None  # rebuilt lazily: cheaper than a full edge loop now

    # --- networkx view -----------------------------------------------------
    def _label(self, node):
        node = int(node)
        if node == self.sink:
            return "sink"
        r, h = divmod(node, self.scene.fill_height + 1)
        return (r, h)

    def to_networkx(self):
        """The same arcs as a networkx ``DiGraph`` (kept in sync by :meth:`update`).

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
    starts = ptr[nodes]
    counts = ptr[nodes + 1] - starts
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offs = np.repeat(starts - np.concatenate([[0], np.cumsum(counts)[:-1]]), counts)
    return offs + np.arange(total)
