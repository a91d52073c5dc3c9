"""One band per field: the model's rule for choosing among equal-cost bands, implemented once.

The rule (docs/model.md, "One band per field"):

1. **Costs are summed forward.** ``D[v]`` is the cost of the cheapest path from
   the split point to ``v``, each value formed as ``D[p] + w(p -> v)`` in one
   float64 addition (Dijkstra from the source, or a DAG sweep). The band's cost
   is ``C = min D[t]`` over the targets.
2. **The end** is the target of smallest node number (smallest r, then
   smallest h: the axis bottom-up, then the surface inside-out) with
   ``D[t] == C``.
3. **Backwards from the end**, each site's predecessor is a *tight* in-neighbour
   ``p`` (``D[p] + w(p -> v) == D[v]`` exactly); among several, the one with
   the fewest steps from the split point along tight arcs, then the smallest
   node number.
4. **Tied ends.** The band's last non-target site is its *exit site* ``x``.
   Every target ``t`` one step from ``x`` with ``D[x] + w(x -> t) == C`` is a
   tied end: the same band with another final step. Observables share the
   band's weight equally among them (:attr:`~shearzone_graph.band.Band.tied_ends`).

Forward engines (scipy, networkx, dag, dag-numba) hand over ``D`` and
:func:`canonical_from_forward` applies steps 2-4. A reverse engine
(incremental) keeps costs-to-go, rounded in the other order, so it cannot
apply step 3 exactly; :func:`canonical_from_reverse` instead *certifies* that
its path is the only one within a relative ``TIE_RTOL`` of the optimum, apart
from the final step (far above any rounding: a forward and a reverse sum of the
same path differ by about ``length * 2**-52``). Then the forward sum along the
path is ``D`` on it, and steps 2 and 4 follow from the exit site alone. If the
certificate fails (a near tie anywhere before the final step: alpha = 1,
equal or zero strengths), the band is recomputed by the reference procedure
(scipy Dijkstra from the source, then steps 2-4). Either way the band, its
cost (bit for bit) and its tied ends are the ones the rule defines.
"""

from __future__ import annotations

import functools

import numpy as np

from ..band import Band, band_from_nodes
from ._numba import numba_missing
from .base import ForwardField, PathOnly, ReverseField

__all__ = ["band_from_field", "canonical_from_forward", "canonical_from_reverse",
           "reference_band", "forward_costs", "TIE_RTOL"]

#: Relative distance to the optimum within which a reverse engine's path counts as tied.
TIE_RTOL = 1e-10


def _in_arcs(graph):
    return graph.in_ptr, graph.in_pos


def forward_costs(graph) -> np.ndarray:
    """``D`` of rule 1 by scipy Dijkstra from the split point (node order, sink last)."""
    from scipy.sparse import csgraph

    return csgraph.dijkstra(graph.csr, directed=True, indices=graph.source)


# --- the kernels (numba when available, the same loops in Python otherwise) ---------------
def _backtrack_py(D, in_ptr, in_pos, tail, weight, source, sink, hop, out):
    """Rules 2-3 from the sink; returns the path length, -2 on a tie without ``hop``, -1 if lost."""
    n = 0
    x = sink
    limit = out.shape[0]
    while True:
        best = -1
        count = 0
        dx = D[x]
        for k in range(in_ptr[x], in_ptr[x + 1]):
            q = in_pos[k]
            p = tail[q]
            if D[p] + weight[q] == dx:
                if hop.shape[0] == 0 or x == sink:
                    count += 1
                    if best < 0 or p < best:
                        best = p
                elif hop[p] == hop[x] - 1 and (best < 0 or p < best):
                    best = p
                    count = 1
        if x != sink and count > 1:
            return -2
        if best < 0:
            return -1
        if n >= limit:
            return -1
        out[n] = best
        n += 1
        if best == source:
            return n
        x = best


def _certify_py(nodes, m, D, ptr, head, weight, is_target, tol):
    """Index of the first path site with a second near-tight out-arc (final step excluded), else -1."""
    for i in range(m - 1):
        x = nodes[i]
        nxt = nodes[i + 1]
        last = i == m - 2
        for q in range(ptr[x], ptr[x + 1]):
            y = head[q]
            if y == nxt or (last and is_target[y]):
                continue
            if weight[q] + D[y] <= D[x] + tol:
                return i
    return -1


def _fold_py(nodes, m, ptr, head, weight):
    """Forward sum of the arc weights along ``nodes[:m]``; -1.0 if a step is not an arc."""
    s = 0.0
    for i in range(m - 1):
        x = nodes[i]
        nxt = nodes[i + 1]
        found = False
        for q in range(ptr[x], ptr[x + 1]):
            if head[q] == nxt:
                s = s + weight[q]
                found = True
                break
        if not found:
            return -1.0
    return s


def _reverse_py(nodes, m, D, ptr, head, weight, is_target, tol, n_h, r_max, sites, ends):
    """The reverse engine's path through rules 2-4 in one pass.

    Certifies ``nodes[:m]`` (as :func:`_certify_py`), folds the forward sum up to the
    exit site (as :func:`_fold_py`), finds the tied ends from the exit site (as
    :func:`_tied_ends`: one addition each, their minimum, the targets attaining it in
    node order, written to ``ends``) and writes the band's ``(r, h)`` rows, its end
    the first tied end, to ``sites``. Returns ``(n_ends, cost, touched)``;
    ``n_ends <= 0`` means "use the reference procedure" (not certified, no target
    reachable from the exit site, or a step that is not an arc).
    """
    if _certify_py(nodes, m, D, ptr, head, weight, is_target, tol) >= 0:
        return 0, np.inf, False
    d_exit = _fold_py(nodes, m - 1, ptr, head, weight)
    if d_exit < 0.0:
        return -1, np.inf, False
    x = nodes[m - 2]
    c = np.inf
    found = False
    for q in range(ptr[x], ptr[x + 1]):
        if is_target[head[q]]:
            v = d_exit + weight[q]
            if not found or v < c:
                c = v
                found = True
    if not found or not np.isfinite(c):
        return 0, np.inf, False
    n_e = 0
    for q in range(ptr[x], ptr[x + 1]):
        t = head[q]
        if is_target[t] and d_exit + weight[q] == c:
            j = n_e                     # insertion in node order (a handful of targets)
            while j > 0 and ends[j - 1] > t:
                ends[j] = ends[j - 1]
                j -= 1
            ends[j] = t
            n_e += 1
    touched = False
    for i in range(m):
        v = nodes[i] if i < m - 1 else ends[0]
        r = v // n_h
        sites[i, 0] = r
        sites[i, 1] = v - r * n_h
        if r == r_max:
            touched = True
    return n_e, c, touched


@functools.lru_cache(maxsize=None)
def _kernels():
    if numba_missing() is None:
        from ._numba import jit

        j = jit()
        g = globals()
        for name in ("_backtrack_py", "_certify_py", "_fold_py", "_reverse_py"):  # callees first
            if not hasattr(g[name], "py_func"):
                # module-level dispatchers: _reverse_py calls the compiled _certify_py and
                # _fold_py by name, and is cached on disk like them
                g[name] = j(g[name])
        return g["_backtrack_py"], g["_certify_py"], g["_fold_py"], g["_reverse_py"]
    return _backtrack_py, _certify_py, _fold_py, _reverse_py


# --- the rule --------------------------------------------------------------------------
def _tied_ends(graph, D_exit: float, exit_node: int, is_target) -> tuple[float, list]:
    """``(C, tied targets)`` of the final step from the exit site (rule 4), in node order."""
    lo, hi = graph.indptr[exit_node], graph.indptr[exit_node + 1]
    heads = graph.head[lo:hi]
    w = graph.weight[lo:hi]
    tgt = is_target[heads]
    vals = D_exit + w[tgt]          # one addition each, as in rule 1
    if vals.size == 0:
        return np.inf, []
    c = vals.min()
    return float(c), [int(t) for t in np.sort(heads[tgt][vals == c])]


def _make_band(graph, nodes, cost, ends, name) -> Band:
    scene = graph.scene
    tied = tuple(tuple(int(v) for v in scene.site(t)) for t in ends)
    return band_from_nodes(scene, nodes, cost, name, tied_ends=tied)


def _hops(graph, D) -> np.ndarray:
    """Fewest steps from the split point along tight arcs (rule 3's first key)."""
    import scipy.sparse as sp
    from scipy.sparse import csgraph

    tight = np.isfinite(D[graph.tail]) & (D[graph.tail] + graph.weight == D[graph.head])
    t = sp.csr_matrix((np.ones(int(tight.sum())), (graph.tail[tight], graph.head[tight])),
                      shape=(graph.n_nodes, graph.n_nodes))
    hop = csgraph.dijkstra(t, directed=True, indices=graph.source, unweighted=True)
    return np.where(np.isfinite(hop), hop, -10.0).astype(np.int64)


def canonical_from_forward(graph, D, name: str) -> Band:
    """The canonical band from forward costs ``D`` (rules 2-4)."""
    D = np.asarray(D, dtype=np.float64)
    cost = D[graph.sink]
    if not np.isfinite(cost):
        raise RuntimeError("no path from the split point to a target (costs overflowed to inf?)")
    back = _kernels()[0]
    in_ptr, in_pos = _in_arcs(graph)
    out = np.empty(graph.n_nodes, dtype=np.int64)
    no_hop = np.zeros(0, dtype=np.int64)
    m = back(D, in_ptr, in_pos, graph.tail, graph.weight, graph.source, graph.sink, no_hop, out)
    if m == -2:
        m = back(D, in_ptr, in_pos, graph.tail, graph.weight, graph.source, graph.sink,
                 _hops(graph, D), out)
    if m < 0:  # pragma: no cover - would mean D is not a forward cost field of this graph
        raise RuntimeError(f"engine {name!r}: its costs are not consistent with the graph's "
                           "weights (backtracking from the end found no tight predecessor)")
    nodes = out[:m][::-1].copy()
    is_target = graph.is_target
    if len(nodes) >= 2:
        _, ends = _tied_ends(graph, D[nodes[-2]], int(nodes[-2]), is_target)
    else:  # pragma: no cover - a band has at least the source and its end
        ends = [int(nodes[-1])]
    return _make_band(graph, nodes, cost, ends if ends else [int(nodes[-1])], name)


def reference_band(graph, name: str = "scipy") -> Band:
    """The canonical band by the reference procedure: scipy Dijkstra, then rules 2-4."""
    return canonical_from_forward(graph, forward_costs(graph), name)


def canonical_from_reverse(graph, D_to_go, nodes, name: str) -> tuple[Band, bool]:
    """The canonical band from a reverse engine's costs-to-go and path.

    Returns ``(band, fell_back)``: ``fell_back`` is true when the path was not
    certified unique and the reference procedure was used.
    """
    nodes = np.ascontiguousarray(nodes, dtype=np.int64)
    D_to_go = np.asarray(D_to_go, dtype=np.float64)
    m = nodes.size
    total = D_to_go[graph.source]
    if m < 2 or not np.isfinite(total):
        raise RuntimeError("no path from the split point to a target (costs overflowed to inf?)")
    scene = graph.scene
    rule = _kernels()[3]
    sites = np.empty((m, 2), dtype=np.int64)
    ends = np.empty(graph.indptr[nodes[m - 2] + 1] - graph.indptr[nodes[m - 2]], dtype=np.int64)
    n_e, c, touched = rule(nodes, m, D_to_go, graph.indptr, graph.head, graph.weight,
                           graph.is_target, TIE_RTOL * total, scene.fill_height + 1,
                           scene.r_max, sites, ends)
    if n_e <= 0:
        return reference_band(graph, name), True
    # the Band of band_from_nodes(scene, body + [ends[0]], c, name, tied_ends), built directly
    n_h = scene.fill_height + 1
    tied = tuple((int(t) // n_h, int(t) % n_h) for t in ends[:n_e])
    end = tied[0]
    sites.setflags(write=False)
    return Band(sites=sites, cost=float(c), kind="closed" if end[0] == 0 else "open", end=end,
                touched_wall=bool(touched) and scene.paths == "free", engine=name,
                tied_ends=tied), False


def band_from_field(graph, field, name: str) -> tuple[Band, bool]:
    """Apply the rule to whatever an engine computed; ``(band, fell_back)``."""
    if isinstance(field, ForwardField):
        return canonical_from_forward(graph, field.D, name), False
    if isinstance(field, ReverseField):
        return canonical_from_reverse(graph, field.D, field.nodes, name)
    if isinstance(field, PathOnly):
        # No field to certify the path with: the rule's own procedure decides.
        return reference_band(graph, name), True
    raise TypeError(f"engine {name!r} returned {type(field).__name__}; expected a ForwardField, "
                    "ReverseField or PathOnly")
