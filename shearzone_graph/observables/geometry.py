"""What one band does to the cut: its ``2 * omega`` field, by flood fill or row crossings.

One band splits the cut: the inner part turns with the disk (omega = 1), the
outer part stands (omega = 0), band sites count 1/2. Inner is the
4-connected region of non-band sites holding the rotating bottom sites
(r < R_s, h = 0); an 8-connected band cannot be crossed 4-connectedly.

A knight move (stencil 16) leaves a gap between two sites that a 4-connected
flood would leak through. The segment passes between them, one on each side:
the one to the right of the direction of travel is outer (the inner region
lies to the left of a band walked from the split point), so it is closed
for the flood, and it keeps omega = 0.

Two ways to the same integers
-----------------------------
:func:`band_omega2_flood` labels the 4-connected regions of the whole lattice:
the definition, kept as the test oracle. :class:`BandGeometry` (which the block
accumulator calls) gets the same integers from the band alone, in ``O(band length)``
per band:

* Close the band into a loop outside the lattice: from its end straight up
  past the surface (open band) or left past the axis (closed band), down
  outside the axis, and back under the bottom to the split point. Inner
  sites are the sites inside that loop, off the band and off the knight
  blockers.
* A horizontal ray from a site towards the axis, at height ``h + 0`` (just
  above the row, so that it never meets a vertex), crosses the loop an odd
  number of times exactly when the site is inside. Each crossing of row
  ``h`` "toggles" insideness from some ``r = t`` on: the outside-the-axis
  part of the loop toggles at ``t = 0`` (every row of an open band; the rows
  below a closed band's end), each band step spanning the row toggles where
  it crosses it, and an open band's closing segment toggles at ``r_end + 1``
  on the surface row. Sorted by ``r``, a row's toggles alternate ``+1, -1,
  ...``: a difference array along ``r``, summed (``cumsum``) only when the
  field is read.
* Band sites then get 1 and blockers 0, by point corrections.

The loop's inside equals the flood fill's inner region when the band (with
its knight blockers threaded in) does not come back next to itself: a
pocket closed off by the band touching itself is not connected to the bottom
and is outer for the flood. Bands that do touch themselves (two wall sites
8-adjacent but three or more steps apart along the band) are rare; they are
detected in ``O(band length)`` and measured by the flood fill, so the
integers are identical in every case. ``tests/unit/test_observables.py`` compares
both on bands of every engine and variant.

"""

from __future__ import annotations

import functools

import numpy as np

from .._numba_args import readonly
from ..rules import Stencil
from ..scene import Scene
from .._jit import jit, numba_missing

__all__ = ["band_omega2", "band_omega2_flood", "band_omega2_directed", "BandGeometry",
           "knight_blockers", "dense_from_updates"]

#: The 4-neighbour connectivity of the flood fill (scipy.ndimage's
#: ``generate_binary_structure(2, 1)``; ndimage itself is imported by the flood fill only, the
#: reference the compiled accumulation is checked against: 0.2 s a process otherwise).
_FOUR = np.array([[False, True, False], [True, True, True], [False, True, False]])
_EIGHT = np.array([(1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)],
                  dtype=np.int64)


def knight_blockers(sites: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sites right of each knight segment, which must stop a 4-connected flood.

    Returns ``(blockers, steps)``: the ``(k, 2)`` blocker sites and the index
    ``i`` of the step ``sites[i] -> sites[i + 1]`` each one belongs to.
    """
    sites = np.asarray(sites, dtype=np.int64)
    d = np.diff(sites, axis=0)
    knight = np.flatnonzero(Stencil.is_knight(d))
    if not knight.size:
        return np.zeros((0, 2), dtype=np.int64), knight
    p = sites[knight]
    d = d[knight]
    dr, dh = d[:, 0], d[:, 1]
    # The two sites straddling the midpoint m = p + d/2 are m +- e, with e a
    # half step along the axis of the odd component; inner is the one with a
    # positive component along the left normal (-dh, dr).
    odd_r = np.abs(dr) == 1
    a = np.where(odd_r[:, None],
                 np.column_stack([p[:, 0] + (dr - 1) // 2, p[:, 1] + dh // 2]),
                 np.column_stack([p[:, 0] + dr // 2, p[:, 1] + (dh - 1) // 2]))
    b = a + np.where(odd_r[:, None], [1, 0], [0, 1])
    # (a - m) . left, doubled to stay in integers
    sa = (2 * a[:, 0] - 2 * p[:, 0] - dr) * (-dh) + (2 * a[:, 1] - 2 * p[:, 1] - dh) * dr
    return np.where((sa > 0)[:, None], b, a), knight


def band_omega2_flood(scene: Scene, sites: np.ndarray) -> np.ndarray:
    """``2 * omega`` of one band by 4-connected flood fill (any path variant).

    The definition, in ``O(lattice)`` per band: the oracle that the
    row-crossing rule is tested against.

    Parameters
    ----------
    scene : Scene
    sites : ndarray of int, shape (k, 2)
        The band's ``(r, h)`` sites in path order.

    Returns
    -------
    ndarray of int8, shape ``scene.shape``
        2 on inner sites, 1 on band sites, 0 elsewhere.
    """
    sites = np.asarray(sites, dtype=np.int64)
    shape = scene.shape
    band = np.zeros(shape, dtype=bool)
    band[sites[:, 0], sites[:, 1]] = True
    wall = band.copy()
    kb, _ = knight_blockers(sites)
    if len(kb):
        wall[kb[:, 0], kb[:, 1]] = True
    from scipy import ndimage

    labels, _ = ndimage.label(~wall, structure=_FOUR)
    seeds = labels[: scene.split_radius, 0]
    seeds = np.unique(seeds[seeds > 0])
    inner = np.isin(labels, seeds) if len(seeds) else np.zeros(shape, dtype=bool)
    out = inner.astype(np.int8) * 2
    out[band] = 1
    return out


def band_omega2_directed(scene: Scene, sites: np.ndarray) -> np.ndarray:
    """``2 * omega`` of a directed band, row by row (no flood fill).

    A directed band has r non-increasing and h non-decreasing, so every row
    it crosses holds one run of band sites, and inner is ``r`` left of the
    run. A knight move ``(-1, +2)`` skips a row, which it crosses at
    ``r - 1/2``; rows above a closed band's end are outer.

    Parameters
    ----------
    scene : Scene
        A directed scene.
    sites : ndarray of int, shape (k, 2)

    Returns
    -------
    ndarray of int8, shape ``scene.shape``
    """
    n_r, n_h = scene.shape
    sites = np.asarray(sites, dtype=np.int64)
    thresh = np.zeros(n_h)          # inner iff r < thresh[h]
    r, h = sites[:, 0], sites[:, 1]
    # first visit of each row is the run's right end; the run's left end is the min
    np.minimum.at(thresh_init := np.full(n_h, np.inf), h, r)
    seen = np.isfinite(thresh_init)
    thresh[seen] = thresh_init[seen]
    d = np.diff(sites, axis=0)
    skip = np.flatnonzero(d[:, 1] == 2)
    if len(skip):
        thresh[h[skip] + 1] = r[skip] - 0.5
    out = (np.arange(n_r)[:, None] < thresh[None, :]).astype(np.int8) * 2
    out[r, h] = 1
    return out


class BandGeometry:
    """Scratch space of one scene for the row-crossing rule (one stamp array)."""

    def __init__(self, scene: Scene):
        self.scene = scene
        self.n_r, self.n_h = scene.shape
        # stamp[r, h] = position of (r, h) along the current wall path, -1 elsewhere;
        # padded by one site on each side so that neighbour look-ups need no bounds test
        self.stamp = np.full((self.n_r + 2, self.n_h + 2), -1, dtype=np.int64)
        self.fallbacks = 0      # bands measured by the flood fill (they touch themselves)
        self.bands = 0

    def touches_itself(self, wall: np.ndarray) -> bool:
        """Whether two wall sites 3 or more steps apart are equal or 8-adjacent."""
        k = _kernels()
        if k is not None:
            return bool(k(self.stamp, readonly(wall)))
        st = self.stamp
        r = wall[:, 0] + 1
        h = wall[:, 1] + 1
        idx = np.arange(len(wall), dtype=np.int64)
        st[r, h] = idx
        try:
            if not np.array_equal(st[r, h], idx):     # a site visited twice
                return True
            for dr, dh in _EIGHT:
                j = st[r + dr, h + dh]
                if np.any((j >= 0) & (np.abs(j - idx) >= 3)):
                    return True
            return False
        finally:
            st[r, h] = -1

    def omega2_updates(self, sites: np.ndarray):
        """Difference-array updates ``(flat positions, values)`` of ``2 * omega``.

        Positions index an ``(n_r + 1, n_h)`` array ``D`` in C order; the band's
        field is ``cumsum(D, axis=0)[:n_r]``. Returns ``None`` when the band
        touches itself (measure it by the flood fill instead).
        """
        n_r, n_h = self.n_r, self.n_h
        sites = np.asarray(sites, dtype=np.int64)
        self.bands += 1
        knights = _knight_kernel()
        if knights is not None and not knights(readonly(sites)):
            kb, wall = _NO_BLOCKERS, sites      # no knight step (always so on stencil 8)
        else:
            kb, kstep = knight_blockers(sites)
            if len(kb):
                wall = np.insert(sites, kstep + 1, kb, axis=0)
            else:
                wall = sites
        if self.touches_itself(wall):
            self.fallbacks += 1
            return None
        k = _omega2_kernel()
        if k is not None:
            return k(readonly(sites), readonly(np.ascontiguousarray(kb, dtype=np.int64)), n_r, n_h)
        return _omega2_updates_numpy(sites, kb, n_r, n_h)


def _omega2_updates_numpy(sites, kb, n_r, n_h):
    """The row-crossing updates of :meth:`BandGeometry.omega2_updates`, in numpy."""
    r, h = sites[:, 0], sites[:, 1]
    lo_is_a = h[:-1] <= h[1:]
    rl = np.where(lo_is_a, r[:-1], r[1:])
    hl = np.where(lo_is_a, h[:-1], h[1:])
    ru = np.where(lo_is_a, r[1:], r[:-1])
    dh = np.abs(np.diff(h))
    # where a step spanning row hl (and hl + 1 for a knight (+-1, +-2)) crosses it,
    # seen from just above the row: the first site right of the crossing
    t = rl + (ru >= rl)
    t2 = rl + (ru > rl)
    one = dh >= 1
    two = dh == 2
    end_r, end_h = int(r[-1]), int(h[-1])
    closed = end_r == 0
    left_rows = np.arange(end_h if closed else n_h, dtype=np.int64)
    tog_t = [np.zeros(left_rows.size, dtype=np.int64), t[one], t2[two]]
    tog_h = [left_rows, hl[one], hl[two] + 1]
    if not closed:          # the closing segment up from the surface end
        tog_t.append(np.array([end_r + 1]))
        tog_h.append(np.array([end_h]))
    tt = np.concatenate(tog_t)
    th = np.concatenate(tog_h)
    key = th * (n_r + 1) + tt              # row-major by (h, t)
    order = np.argsort(key, kind="stable")
    key = key[order]
    th = th[order]
    tt = tt[order]
    row_start = np.searchsorted(key, th * (n_r + 1), side="left")
    k_in_row = np.arange(key.size) - row_start
    sign = 1 - 2 * (k_in_row & 1)           # +1, -1, +1, ... along each row
    # insideness (before corrections) at the band sites and the blockers
    pts = np.concatenate([sites, kb]) if len(kb) else sites
    pk = pts[:, 1] * (n_r + 1) + pts[:, 0]
    below = np.searchsorted(key, pk, side="right") - np.searchsorted(
        key, pts[:, 1] * (n_r + 1), side="left")
    inside = below & 1
    n_band = len(sites)
    want = np.zeros(len(pts), dtype=np.int64)
    want[:n_band] = 1                        # band sites 1, blockers 0
    corr = want - 2 * inside
    pos = np.concatenate([tt * n_h + th, pts[:, 0] * n_h + pts[:, 1],
                          (pts[:, 0] + 1) * n_h + pts[:, 1]])
    val = np.concatenate([2 * sign, corr, -corr])
    return pos, val


@functools.lru_cache(maxsize=None)
def _omega2_kernel():
    """The row-crossing updates compiled (numba), or None without numba.

    The same toggles as :func:`_omega2_updates_numpy`, gathered row by row
    (each row's few toggles sorted by insertion) instead of one global sort;
    the updates come in another order, with the same sums.
    """
    if numba_missing():
        return None

    @jit()
    def omega2(sites, kb, n_r, n_h):
        k = sites.shape[0]
        end_r = sites[k - 1, 0]
        end_h = sites[k - 1, 1]
        closed = end_r == 0
        n_left = end_h if closed else n_h
        cnt = np.zeros(n_h + 1, dtype=np.int64)
        for row in range(n_left):
            cnt[row] += 1
        for i in range(k - 1):
            dh = abs(sites[i + 1, 1] - sites[i, 1])
            hl = min(sites[i, 1], sites[i + 1, 1])
            if dh >= 1:
                cnt[hl] += 1
            if dh == 2:
                cnt[hl + 1] += 1
        if not closed:
            cnt[end_h] += 1
        start = np.zeros(n_h + 2, dtype=np.int64)
        for row in range(n_h + 1):
            start[row + 1] = start[row] + cnt[row]
        fill = start[:-1].copy()
        T = np.empty(start[n_h + 1], dtype=np.int64)
        for row in range(n_left):
            T[fill[row]] = 0
            fill[row] += 1
        for i in range(k - 1):
            if sites[i, 1] <= sites[i + 1, 1]:
                rl, hl, ru = sites[i, 0], sites[i, 1], sites[i + 1, 0]
            else:
                rl, hl, ru = sites[i + 1, 0], sites[i + 1, 1], sites[i, 0]
            dh = abs(sites[i + 1, 1] - sites[i, 1])
            if dh >= 1:
                T[fill[hl]] = rl + (1 if ru >= rl else 0)
                fill[hl] += 1
            if dh == 2:
                T[fill[hl + 1]] = rl + (1 if ru > rl else 0)
                fill[hl + 1] += 1
        if not closed:
            T[fill[end_h]] = end_r + 1
            fill[end_h] += 1
        for row in range(n_h + 1):            # each row's toggles by r (insertion sort)
            for a in range(start[row] + 1, start[row + 1]):
                v = T[a]
                b = a - 1
                while b >= start[row] and T[b] > v:
                    T[b + 1] = T[b]
                    b -= 1
                T[b + 1] = v
        n_t = start[n_h + 1]
        n_p = k + kb.shape[0]
        pos = np.empty(n_t + 2 * n_p, dtype=np.int64)
        val = np.empty(n_t + 2 * n_p, dtype=np.int64)
        for row in range(n_h + 1):
            for a in range(start[row], start[row + 1]):
                pos[a] = T[a] * n_h + row
                val[a] = 2 if (a - start[row]) % 2 == 0 else -2
        for j in range(n_p):
            if j < k:
                r, h, want = sites[j, 0], sites[j, 1], 1      # band sites 1
            else:
                r, h, want = kb[j - k, 0], kb[j - k, 1], 0    # knight blockers 0
            below = 0
            for a in range(start[h], start[h + 1]):
                if T[a] <= r:
                    below += 1
            corr = want - 2 * (below & 1)
            pos[n_t + 2 * j] = r * n_h + h
            val[n_t + 2 * j] = corr
            pos[n_t + 2 * j + 1] = (r + 1) * n_h + h
            val[n_t + 2 * j + 1] = -corr
        return pos, val

    return omega2


_NO_BLOCKERS = np.zeros((0, 2), dtype=np.int64)
_NO_BLOCKERS.setflags(write=False)


@functools.lru_cache(maxsize=None)
def _knight_kernel():
    """Whether a path has a knight step (``rules.Stencil.is_knight``), compiled; None without numba."""
    if numba_missing():
        return None

    @jit()
    def has_knight(sites):
        for i in range(sites.shape[0] - 1):
            dr = abs(sites[i + 1, 0] - sites[i, 0])
            dh = abs(sites[i + 1, 1] - sites[i, 1])
            if dr + dh == 3 and max(dr, dh) == 2:
                return True
        return False

    return has_knight


@functools.lru_cache(maxsize=None)
def _kernels():
    """The compiled :meth:`BandGeometry.touches_itself` (numba), or None without numba."""
    if numba_missing():
        return None

    @jit()
    def touches_itself(st, wall):
        n = wall.shape[0]
        hit = False
        for i in range(n):
            r = wall[i, 0] + 1
            h = wall[i, 1] + 1
            if st[r, h] >= 0:
                hit = True               # a site visited twice
            st[r, h] = i
        if not hit:
            for i in range(n):
                r = wall[i, 0] + 1
                h = wall[i, 1] + 1
                for dr in range(-1, 2):
                    for dh in range(-1, 2):
                        if dr == 0 and dh == 0:
                            continue
                        j = st[r + dr, h + dh]
                        if j >= 0 and abs(j - i) >= 3:
                            hit = True
                            break
                    if hit:
                        break
                if hit:
                    break
        for i in range(n):
            st[wall[i, 0] + 1, wall[i, 1] + 1] = -1
        return hit

    return touches_itself


def dense_from_updates(scene: Scene, pos: np.ndarray, val: np.ndarray) -> np.ndarray:
    n_r, n_h = scene.shape
    D = np.zeros((n_r + 1) * n_h, dtype=np.int64)
    np.add.at(D, pos, val)
    return np.cumsum(D.reshape(n_r + 1, n_h), axis=0)[:n_r]


def band_omega2(scene: Scene, sites: np.ndarray) -> np.ndarray:
    """``2 * omega`` of one band (any path variant), by the row-crossing rule.

    Equal to :func:`band_omega2_flood` for every band; a band that touches
    itself is measured by the flood fill.

    Parameters
    ----------
    scene : Scene
    sites : ndarray of int, shape (k, 2)
        The band's ``(r, h)`` sites in path order.

    Returns
    -------
    ndarray of int8, shape ``scene.shape``
    """
    up = BandGeometry(scene).omega2_updates(sites)
    if up is None:
        return band_omega2_flood(scene, sites)
    return dense_from_updates(scene, *up).astype(np.int8)

