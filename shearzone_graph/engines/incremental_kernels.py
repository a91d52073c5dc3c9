"""The compiled kernels of the incremental engine (:mod:`.incremental`).

Plain functions, compiled by :func:`kernels` with the package's one decorator
(numba is optional). Integer arguments between kernels are passed as int64 (node
numbers are int32 in the arrays, counters int64, literals Literal[int]): one
compiled signature per helper, not four.

The queue is an indexed 4-ary heap: ``hkey[i], hnode[i]`` for slot ``i``,
``where[x]`` the slot of node ``x`` (-1 if not queued), ``hkey[where[x]] == D[x]``;
children of slot ``i``: ``4i+1 .. 4i+4``.

The lattice, read implicitly. The arcs are those of a regular grid: a node whose
``K`` moves all lead to sites (``K`` arcs in the CSR) has its ``m``-th arc to
``x + off[m]`` with weight ``(tf u_x + hf u_z) st[m]``, and a node with ``K``
arcs entering it has them from ``x - off[m]``, one per move. For those nodes the
kernels compute the neighbours from the offsets and the weights from the
strengths, with the expression of :func:`shearzone_graph.graph._k_weight` in its
order of operations, instead of reading about 100 bytes of arc data per node;
the targets, the sink and the lattice's rim keep the CSR. ``kfull`` is ``K``
when the engine has checked that every weight equals that expression of its
copy of the strengths ``ue`` (see :func:`_k_check_all` and :func:`_k_update`),
else -1 (the CSR everywhere). The arcs are visited in CSR order either way, so
the values, pointers and queue are the same to the bit.
"""

from __future__ import annotations

import functools

import numpy as np

from ._numba import read_path as _k_read_path  # noqa: F401 (compiled by name in kernels())

__all__ = ["kernels", "BLOCK_BITS"]

#: After a refresh the boundary values are computed block by block of
#: ``2**BLOCK_BITS`` consecutive node numbers.
BLOCK_BITS = 9


def _k_weight(tf, hf, ut, uh, dl):
    # the graph's expression (shearzone_graph.graph._k_weight), operation for operation
    if tf == 0.0:
        return uh * dl
    return (tf * ut + hf * uh) * dl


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


def _k_propagate(rptr, rtail, rw, D, succ, hkey, hnode, where, size, stop, rtol,
                 kfull, off, st, ue, tf, hf, sink):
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
        k0 = rptr[x]
        k1 = rptr[x + 1]
        if k1 - k0 == kfull and x != sink:
            # every move enters x: tails x - off[m], in CSR order (tails ascending)
            ux = ue[x]
            hx = hf * ux
            for m in range(kfull - 1, -1, -1):
                y = x - off[m]
                if tf == 0.0:
                    nd = ux * st[m] + key
                else:
                    nd = (tf * ue[y] + hx) * st[m] + key
                if nd < D[y]:
                    D[y] = nd
                    succ[y] = x
                    i = where[y]
                    if i < 0:
                        _k_sift_up(hkey, hnode, where, np.int64(size), nd, np.int64(y))
                        size += 1
                    else:
                        _k_sift_up(hkey, hnode, where, np.int64(i), nd, np.int64(y))
        else:
            for kk in range(k0, k1):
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


def _k_full_solve(rptr, rtail, rw, sink, stop, rtol, D, succ, hkey, hnode, where, size,
                  kfull, off, st, ue, tf, hf):
    for i in range(size):
        where[hnode[i]] = -1
    D[:] = np.inf
    succ[:] = -1
    D[sink] = 0.0
    size = _k_queue(hkey, hnode, where, np.int64(0), np.int64(sink), 0.0)
    return _k_propagate(rptr, rtail, rw, D, succ, hkey, hnode, where, size, stop, rtol,
                        kfull, off, st, ue, tf, hf, sink)


def _k_check_all(rptr, rtail, rfwd, fmove, steps, rw, ue, tf, hf):
    """Whether every reversed weight equals the expression of ``ue`` (the implicit lattice)."""
    for x in range(rptr.size - 1):
        ux = ue[x]
        for kk in range(rptr[x], rptr[x + 1]):
            if rw[kk] != _k_weight(tf, hf, ue[rtail[kk]], ux, steps[fmove[rfwd[kk]]]):
                return False
    return True


def _k_update(pos, fptr, ftail, fhead, fmove, steps, w, rptr, rtail, rfwd, rw, rpos, D, succ,
              hkey, hnode, where, size, stop, rtol, invalid, queue, stack,
              kfull, off, st, ue, ueb, ub, u, tf, hf, cnt, sink):
    """The repair after a refresh. Returns ``(invalidated, settled, size, implicit)``.

    0. Copy the new weights into the reversed order and the changed strengths into
       ``ue``. With ``kfull > 0`` every notified arc's weight is checked against the
       expression of ``ue``, and a site whose strength changed must have all its arcs
       notified (``cnt`` counts them), else they are checked one by one; on a mismatch
       the repair reads the CSR (``implicit`` 0 returned).
    1. Classify each notified arc with the old values (one pass with 0.).
    """
    n_pos = pos.size
    nq = 0
    decrease = np.empty(n_pos, dtype=np.int64)
    n_dec = 0
    nc = 0
    ok = kfull > 0
    for i in range(n_pos):
        p = pos[i]
        wp = w[p]
        rw[rpos[p]] = wp
        t = ftail[p]
        h = fhead[p]
        if kfull > 0:
            if cnt[t] > 0 or ueb[t] != ub[t]:
                if cnt[t] == 0:
                    stack[nc] = t
                    nc += 1
                    ue[t] = u[t]
                cnt[t] += 1
            if cnt[h] > 0 or ueb[h] != ub[h]:
                if cnt[h] == 0:
                    stack[nc] = h
                    nc += 1
                    ue[h] = u[h]
                cnt[h] += 1
            if wp != _k_weight(tf, hf, ue[t], ue[h], steps[fmove[p]]):
                ok = False
        # roots of invalidated subtrees (a tree arc got dearer), decreases
        c = wp + D[h]
        if succ[t] == h and c > D[t]:
            if invalid[t] == 0:
                invalid[t] = 1
                queue[nq] = t
                nq += 1
        elif c < D[t]:
            decrease[n_dec] = p
            n_dec += 1
    for i in range(nc):
        x = stack[i]
        if cnt[x] != fptr[x + 1] - fptr[x] + rptr[x + 1] - rptr[x]:
            ux = ue[x]     # not every arc of a changed site notified: check them all
            for q in range(fptr[x], fptr[x + 1]):
                if w[q] != _k_weight(tf, hf, ux, ue[fhead[q]], steps[fmove[q]]):
                    ok = False
            for kk in range(rptr[x], rptr[x + 1]):
                q = rfwd[kk]
                if w[q] != _k_weight(tf, hf, ue[rtail[kk]], ux, steps[fmove[q]]):
                    ok = False
        cnt[x] = 0
    if not ok:
        kfull = -1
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
        k0 = rptr[x]
        k1 = rptr[x + 1]
        if k1 - k0 == kfull and x != sink:
            for m in range(kfull - 1, -1, -1):
                y = x - off[m]
                if succ[y] == x and invalid[y] == 0:
                    invalid[y] = 1
                    queue[nq] = y
                    nq += 1
                    stack[top] = y
                    top += 1
        else:
            for kk in range(k0, k1):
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
        q0 = fptr[x]
        q1 = fptr[x + 1]
        if q1 - q0 == kfull:
            # every move leaves x: heads x + off[m], in CSR order (heads ascending)
            ux = ue[x]
            tx = tf * ux
            for m in range(kfull):
                z = x + off[m]
                if invalid[z] == 0:
                    if tf == 0.0:
                        c = ue[z] * st[m] + D[z]
                    else:
                        c = (tx + hf * ue[z]) * st[m] + D[z]
                    if c < best:
                        best = c
                        bz = z
        else:
            for q in range(q0, q1):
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
    res = _k_propagate(rptr, rtail, rw, D, succ, hkey, hnode, where, size, stop, rtol,
                       kfull, off, st, ue, tf, hf, sink)
    out = np.empty(4, dtype=np.int64)
    out[0] = nq
    out[1] = res[0]
    out[2] = res[1]
    out[3] = 1 if ok else 0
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
def kernels():
    """Compile (once, cached on disk) and return the kernels.

    The queue is an indexed 4-ary heap holding each node at most once, so
    ``n_nodes`` slots always suffice.
    """
    import numba

    from ._numba import jit as _jit

    jit = _jit()
    g = globals()
    for name in ('_k_weight', '_k_sift_up', '_k_sift_down', '_k_queue', '_k_propagate',
                 '_k_full_solve', '_k_check_all', '_k_update', '_k_scan_changes',
                 '_k_read_path'):   # callees first
        if not hasattr(g[name], "py_func"):
            # module-level functions calling module-level dispatchers: cached on disk
            # (closures over other kernels were recompiled in every process)
            g[name] = jit(g[name])

    class K:
        pass

    k = K()
    for name in ('propagate', 'full_solve', 'check_all', 'update', 'scan_changes',
                 'read_path'):
        setattr(k, name, g["_k_" + name])
    k.numba_version = numba.__version__
    return k
