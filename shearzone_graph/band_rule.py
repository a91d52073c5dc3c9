"""One band per field: the model's rule for choosing among equal-cost bands, implemented once.

The rule belongs to the model, beside the band, not to any engine: an engine computes a
field (:class:`ForwardField` costs from the split point, :class:`ReverseField` costs-to-go
with its path, or just a :class:`PathOnly` path) and this module makes the band of it.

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
equal or zero strengths), steps 1-4 are applied to forward costs from
:func:`near_forward_costs`: a search from the source directed by the reverse
field, exact on every path within the band's cost (all that steps 2-4 read),
a few hundred nodes instead of the lattice. Either way the band, its cost
(bit for bit) and its tied ends are the ones the rule defines.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ._jit import numba_missing
from .band import Band, band_from_nodes

@dataclass
class ForwardField:
    """Costs from the split point, node order (sink last): ``D[source] = 0``."""

    D: np.ndarray


@dataclass
class ReverseField:
    """Costs-to-go to the sink, node order, and the engine's own path (source first, sink excluded).

    ``exact_below``: every cost-to-go whose true value is below it is exact in ``D``,
    every other entry an upper bound (``inf`` for a complete field; the default 0 states
    nothing). The band rule's fallback uses it to direct its forward search.
    """

    D: np.ndarray
    nodes: np.ndarray
    exact_below: float = 0.0


@dataclass
class PathOnly:
    """A path (source first, sink excluded) without a field."""

    nodes: np.ndarray


__all__ = ["band_from_field", "canonical_from_forward", "canonical_from_reverse",
           "reference_band", "forward_costs", "near_forward_costs", "TIE_RTOL", "ForwardField",
           "ReverseField", "PathOnly"]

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


def _near_forward_py(ptr, head, weight, to_go, exact_below, source, sink, limit, F, final):
    """Rule 1's forward costs on every node of a path from the split point costing <= ``limit``.

    A forward search from the source keyed by ``F[v] + h(v)`` with the potential
    ``h(v) = min(to_go[v], exact_below)``: a lower bound on the cost-to-go when
    every true cost-to-go below ``exact_below`` is exact in ``to_go`` and every
    other entry at least ``exact_below`` (``exact_below = 0``: ``h = 0``, a plain
    Dijkstra). A node improved after it was taken is taken again (the potential
    may be inconsistent by rounding), so the values taken are the minimum over
    paths of the forward sums, as a full Dijkstra gives them, and ``final``
    marks every node whose key is below ``limit``. ``F`` (all ``inf`` on entry)
    keeps only those. Returns the number of such nodes, or -1 if the sink's key
    exceeds ``limit``.
    """
    cap = 1024
    hk = np.empty(cap)
    hg = np.empty(cap)
    hn = np.empty(cap, dtype=np.int64)
    touched = np.empty(cap, dtype=np.int64)
    n_t = 0
    size = 0
    F[source] = 0.0
    hk[0] = min(to_go[source], exact_below)
    hg[0] = 0.0
    hn[0] = source
    size = 1
    touched[0] = source
    n_t = 1
    n_final = 0
    while size > 0:
        key = hk[0]
        if key > limit:
            break
        g = hg[0]
        x = hn[0]
        size -= 1
        if size > 0:              # binary heap: the last entry sifts down from the root
            lk, lg, ln = hk[size], hg[size], hn[size]
            i = 0
            while True:
                c = 2 * i + 1
                if c >= size:
                    break
                if c + 1 < size and hk[c + 1] < hk[c]:
                    c += 1
                if hk[c] >= lk:
                    break
                hk[i], hg[i], hn[i] = hk[c], hg[c], hn[c]
                i = c
            hk[i], hg[i], hn[i] = lk, lg, ln
        if g != F[x]:
            continue              # an entry of a value improved since
        if final[x] == 0:
            final[x] = 1
            n_final += 1
        for q in range(ptr[x], ptr[x + 1]):
            y = head[q]
            ng = g + weight[q]
            if ng < F[y]:
                if F[y] == np.inf:
                    if n_t == touched.size:
                        t2 = np.empty(2 * n_t, dtype=np.int64)
                        t2[:n_t] = touched
                        touched = t2
                    touched[n_t] = y
                    n_t += 1
                F[y] = ng
                if size == hk.size:
                    k2 = np.empty(2 * size)
                    g2 = np.empty(2 * size)
                    n2 = np.empty(2 * size, dtype=np.int64)
                    k2[:size] = hk[:size]
                    g2[:size] = hg[:size]
                    n2[:size] = hn[:size]
                    hk, hg, hn = k2, g2, n2
                nk = ng + min(to_go[y], exact_below)
                i = size
                size += 1
                while i > 0:
                    par = (i - 1) >> 1
                    if hk[par] <= nk:
                        break
                    hk[i], hg[i], hn[i] = hk[par], hg[par], hn[par]
                    i = par
                hk[i], hg[i], hn[i] = nk, ng, y
    for i in range(n_t):          # values not taken below the limit: not kept
        v = touched[i]
        if final[v] == 0:
            F[v] = np.inf
    if final[sink] == 0:
        return -1
    return n_final


@functools.lru_cache(maxsize=None)
def _kernels():
    if numba_missing() is None:
        from ._jit import jit

        j = jit()
        g = globals()
        for name in ("_backtrack_py", "_certify_py", "_fold_py", "_reverse_py",
                     "_near_forward_py"):  # callees first
            if not hasattr(g[name], "py_func"):
                # module-level dispatchers: _reverse_py calls the compiled _certify_py and
                # _fold_py by name, and is cached on disk like them
                g[name] = j(g[name])
        return (g["_backtrack_py"], g["_certify_py"], g["_fold_py"], g["_reverse_py"],
                g["_near_forward_py"])
    return _backtrack_py, _certify_py, _fold_py, _reverse_py, _near_forward_py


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
        raise RuntimeError(f"engine {name!r}: rule 1 (costs summed forward): the cheapest target "
                           f"costs {cost!r}: no path from the split point to a target (costs "
                           "overflowed to inf?)")
    back = _kernels()[0]
    in_ptr, in_pos = _in_arcs(graph)
    out = np.empty(graph.n_nodes, dtype=np.int64)
    no_hop = np.zeros(0, dtype=np.int64)
    m = back(D, in_ptr, in_pos, graph.tail, graph.weight, graph.source, graph.sink, no_hop, out)
    if m == -2:
        m = back(D, in_ptr, in_pos, graph.tail, graph.weight, graph.source, graph.sink,
                 _hops(graph, D), out)
    if m < 0:  # pragma: no cover - would mean D is not a forward cost field of this graph
        raise RuntimeError(f"engine {name!r}: rule 3 (each site's predecessor is tight): "
                           f"backtracking from the end (cost {cost!r}) found a site without "
                           "one: its costs are not consistent with the graph's weights")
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


def near_forward_costs(graph, D_to_go, exact_below: float = 0.0, limit: float | None = None):
    """Rule 1's ``D`` on every node of a path from the split point costing at most ``limit``.

    ``inf`` elsewhere, or ``None`` if no path costs that little. ``limit`` defaults
    to ``D_to_go[source] (1 + 4 TIE_RTOL)``. ``D_to_go`` and ``exact_below`` are a
    reverse engine's field (:class:`~shearzone_graph.engines.ReverseField`): they
    direct the search (only nodes whose forward cost plus a lower bound on their
    cost-to-go is below ``limit`` are taken), and do not enter the values. Rules 2-4
    read ``D`` only on tight arcs into the band, whose tails lie on optimal paths,
    so :func:`canonical_from_forward` gives the band the complete field gives.
    """
    to_go = np.asarray(D_to_go, dtype=np.float64)
    if limit is None:
        limit = float(to_go[graph.source]) * (1.0 + 4 * TIE_RTOL)
    F = np.full(graph.n_nodes, np.inf)
    final = np.zeros(graph.n_nodes, dtype=np.uint8)
    n = _kernels()[4](graph.indptr, graph.head, graph.weight, to_go, float(exact_below),
                      graph.source, graph.sink, float(limit), F, final)
    return None if n < 0 else F


def canonical_from_reverse(graph, D_to_go, nodes, name: str,
                           exact_below: float = 0.0) -> tuple[Band, bool]:
    """The canonical band from a reverse engine's costs-to-go and path.

    Returns ``(band, fell_back)``: ``fell_back`` is true when the path was not
    certified unique and the rule's own procedure was used: forward costs, then
    rules 2-4. The forward costs come from :func:`near_forward_costs`, directed by
    the field (``exact_below`` as in :class:`~shearzone_graph.engines.ReverseField`);
    if it finds no path within the limit (a field that is not what it claims), from
    the reference procedure.
    """
    nodes = np.ascontiguousarray(nodes, dtype=np.int64)
    D_to_go = np.asarray(D_to_go, dtype=np.float64)
    m = nodes.size
    total = D_to_go[graph.source]
    if m < 2 or not np.isfinite(total):
        raise RuntimeError(f"engine {name!r}: rule 1 (costs summed forward): its cost-to-go from "
                           f"the split point is {total!r} along {m} sites: no path from the "
                           "split point to a target (costs overflowed to inf?)")
    scene = graph.scene
    rule = _kernels()[3]
    sites = np.empty((m, 2), dtype=np.int64)
    ends = np.empty(graph.indptr[nodes[m - 2] + 1] - graph.indptr[nodes[m - 2]], dtype=np.int64)
    n_e, c, touched = rule(nodes, m, D_to_go, graph.indptr, graph.head, graph.weight,
                           graph.is_target, TIE_RTOL * total, scene.fill_height + 1,
                           scene.r_max, sites, ends)
    if n_e <= 0:
        F = near_forward_costs(graph, D_to_go, exact_below)
        if F is None:
            return reference_band(graph, name), True
        return canonical_from_forward(graph, F, name), True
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
        return canonical_from_reverse(graph, field.D, field.nodes, name, field.exact_below)
    if isinstance(field, PathOnly):
        # No field to certify the path with: the rule's own procedure decides.
        return reference_band(graph, name), True
    raise TypeError(f"engine {name!r} returned {type(field).__name__}; expected a ForwardField, "
                    "ReverseField or PathOnly")
