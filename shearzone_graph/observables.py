"""What one band does to the cut, and how the ensemble is accumulated.

One band splits the cut: the inner part turns with the disk (omega = 1), the
outer part stands (omega = 0), band sites count 1/2. Inner is the
4-connected region of non-band sites holding the rotating bottom sites
(r < R_s, h = 0); an 8-connected band cannot be crossed 4-connectedly.

A knight move (stencil 16) leaves a gap between two sites that a 4-connected
flood would leak through. The segment passes between them, one on each side:
the one to the right of the direction of travel is outer (the inner region
lies to the left of a band walked from the split point), so it is closed
for the flood, and it keeps omega = 0.

Fields are accumulated as integers (``2 * omega``: 2 inner, 1 band), so sums
are exact and a resumed run reproduces an uninterrupted one bit for bit.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from .scene import Scene

__all__ = ["band_omega2", "band_omega2_flood", "band_omega2_directed", "BlockAccumulator",
           "OBSERVABLES"]

OBSERVABLES = ("omega", "occurrence", "ends", "costs")

_FOUR = ndimage.generate_binary_structure(2, 1)


def _knight_blockers(sites: np.ndarray) -> np.ndarray:
    """Sites right of each knight segment, which must stop a 4-connected flood."""
    d = np.diff(sites, axis=0)
    knight = (np.abs(d).sum(axis=1) == 3)
    if not knight.any():
        return np.zeros((0, 2), dtype=np.int64)
    p = sites[:-1][knight]
    d = d[knight]
    # The two sites straddling the midpoint m = p + d/2 are m +- e, with e a
    # half step along the axis of the odd component; inner is the one with a
    # positive component along the left normal (-dh, dr).
    odd_r = (np.abs(d[:, 0]) == 1)
    out = np.empty_like(p)
    for i in range(len(p)):
        dr, dh = int(d[i, 0]), int(d[i, 1])
        if odd_r[i]:
            a = (p[i, 0] + (dr - 1) // 2, p[i, 1] + dh // 2)   # left of m in r
            b = (a[0] + 1, a[1])
        else:
            a = (p[i, 0] + dr // 2, p[i, 1] + (dh - 1) // 2)   # below m in h
            b = (a[0], a[1] + 1)
        m = (p[i, 0] + dr / 2, p[i, 1] + dh / 2)
        left = (-dh, dr)
        sa = (a[0] - m[0]) * left[0] + (a[1] - m[1]) * left[1]
        out[i] = b if sa > 0 else a
    return out


def band_omega2_flood(scene: Scene, sites: np.ndarray) -> np.ndarray:
    """``2 * omega`` of one band by 4-connected flood fill (any path variant)."""
    shape = scene.shape
    band = np.zeros(shape, dtype=bool)
    band[sites[:, 0], sites[:, 1]] = True
    wall = band.copy()
    kb = _knight_blockers(sites)
    if len(kb):
        wall[kb[:, 0], kb[:, 1]] = True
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
    """
    n_r, n_h = scene.shape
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


def band_omega2(scene: Scene, sites: np.ndarray) -> np.ndarray:
    """``2 * omega`` of one band: the row rule for directed scenes, else the flood fill."""
    if scene.paths == "directed":
        return band_omega2_directed(scene, sites)
    return band_omega2_flood(scene, sites)


class BlockAccumulator:
    """Sums of per-band fields in blocks of consecutive bands.

    Blocks start one band long; whenever ``2 * max_blocks`` blocks are
    complete, neighbours are merged and the block length doubles. Burn-in is
    discarded in whole blocks, and the blocks feed the jackknife error bars.
    Storage is ``O(max_blocks * lattice)``, independent of the run length.
    """

    def __init__(self, shape, fields, max_blocks: int = 16):
        self.shape = tuple(shape)
        self.fields = tuple(fields)
        self.max_blocks = int(max_blocks)
        self.block_len = 1
        self.done = {f: [] for f in self.fields}   # complete blocks
        self.cur = {f: np.zeros(self.shape, dtype=np.int32) for f in self.fields}
        self.cur_n = 0
        self.n_done = 0                             # bands in complete blocks

    def add(self, name: str, where, value) -> None:
        """Add ``value`` at ``where`` (an index expression) to field ``name``."""
        self.cur[name][where] += value

    def add_field(self, name: str, arr) -> None:
        self.cur[name] += arr

    def close_band(self) -> None:
        self.cur_n += 1
        if self.cur_n == self.block_len:
            for f in self.fields:
                self.done[f].append(self.cur[f])
                self.cur[f] = np.zeros(self.shape, dtype=np.int32)
            self.n_done += self.cur_n
            self.cur_n = 0
            if self.fields and len(self.done[self.fields[0]]) == 2 * self.max_blocks:
                for f in self.fields:
                    b = self.done[f]
                    self.done[f] = [b[2 * i] + b[2 * i + 1] for i in range(self.max_blocks)]
                self.block_len *= 2

    def blocks(self, name: str, skip_bands: int = 0):
        """Blocks of ``name`` from band ``skip_bands`` on (rounded up to a block boundary).

        Returns ``(blocks, lengths, first_band)``. The block being filled is
        included with its own (shorter) length, so every band after the
        burn-in is used; estimators weight blocks by length.
        """
        first = -(-skip_bands // self.block_len)   # ceil: only whole blocks after burn-in
        bl = list(self.done[name][first:])
        lens = [self.block_len] * len(bl)
        if self.cur_n and first * self.block_len <= self.n_done:
            bl.append(self.cur[name])
            lens.append(self.cur_n)
        return bl, lens, min(first * self.block_len, self.n_done)

    def state(self) -> dict:
        d = {"block_len": self.block_len, "cur_n": self.cur_n, "n_done": self.n_done,
             "max_blocks": self.max_blocks, "shape": list(self.shape), "fields": list(self.fields)}
        arrays = {}
        for f in self.fields:
            arrays[f"cur_{f}"] = self.cur[f]
            arrays[f"done_{f}"] = (np.stack(self.done[f]) if self.done[f]
                                   else np.zeros((0,) + self.shape, dtype=np.int32))
        return d, arrays

    @classmethod
    def from_state(cls, d: dict, arrays: dict) -> "BlockAccumulator":
        acc = cls(d["shape"], d["fields"], d["max_blocks"])
        acc.block_len, acc.cur_n, acc.n_done = d["block_len"], d["cur_n"], d["n_done"]
        for f in acc.fields:
            acc.cur[f] = np.array(arrays[f"cur_{f}"], dtype=np.int32)
            acc.done[f] = [np.array(b, dtype=np.int32) for b in arrays[f"done_{f}"]]
        return acc
