"""The block accumulator: exact integer sums of per-band fields, in blocks whose length doubles.

Fields are accumulated as integers (``2 * omega``: 2 inner, 1 band), so sums
are exact and a resumed run reproduces an uninterrupted one bit for bit. How
one band enters a field is the band geometry's
(:mod:`shearzone_graph.observables.geometry`).
"""

from __future__ import annotations

from typing import Iterable

import numpy as np

from ..scene import Scene
from .geometry import BandGeometry
from .registry import FIELDS, REGISTRY

__all__ = ["BlockAccumulator", "FIELDS"]



class _Sparse:
    """A block held as its updates (flat positions and int64 values) until it is dense.

    Adding to it is ``O(updates)``; :meth:`dense` sums the updates into a new
    array once (integers: the order of the additions does not matter).
    """

    __slots__ = ("pos", "val", "count")

    def __init__(self):
        self.pos, self.val, self.count = [], [], 0

    def add(self, pos, val) -> None:
        self.pos.append(pos)
        self.val.append(val)
        self.count += len(pos)

    def extend(self, other: "_Sparse") -> None:
        self.pos += other.pos
        self.val += other.val
        self.count += other.count

    def into(self, arr: np.ndarray) -> np.ndarray:
        """Add the updates into ``arr`` (in place) and return it."""
        if self.count:
            np.add.at(arr.reshape(-1), np.concatenate(self.pos), np.concatenate(self.val))
        return arr

    def dense(self, shape) -> np.ndarray:
        return self.into(np.zeros(shape, dtype=np.int64))


class BlockAccumulator:
    """Exact integer sums of per-band fields, in blocks of consecutive bands.

    Blocks start one band long; whenever ``2 * max_blocks`` blocks are
    complete, neighbours are merged and the block length doubles. Burn-in is
    discarded in whole blocks, and the blocks feed the jackknife error bars.
    Storage is ``O(max_blocks * lattice)``, independent of the run length;
    the work per band is ``O(band length)``.

    Parameters
    ----------
    scene : Scene
        The scene whose bands are accumulated (a shape tuple is accepted for
        the dense methods :meth:`add` and :meth:`add_field` only).
    fields : iterable of {"omega", "occurrence"}
        Field observables (:data:`~shearzone_graph.observables.registry.FIELDS`).
    max_blocks : int
    band_weight : int
        The sum of the weights given to :meth:`add_band` between two
        :meth:`close_band` calls (checked there). Ties share a band among its
        ``k`` tied ends with integer weights ``band_weight // k``; choose
        ``band_weight`` divisible by every ``k`` that can occur (840, the
        least common multiple of 1..8, serves up to 8 tied ends).

    Notes
    -----
    How the band dynamics calls it, once per band::

        acc = BlockAccumulator(scene, ("omega", "occurrence"), max_blocks, band_weight=W)
        for sites_k, w_k in zip(paths_of_tied_ends, weights):   # sum(w_k) == W
            acc.add_band(sites_k, w_k)
        acc.close_band()

    and to read it, ``blocks, lengths, first = acc.blocks("omega", burn_in)``:
    each block holds the int64 sum over its bands of ``weight * 2 * omega_b``
    (``omega``) or ``weight * [site on band]`` (``occurrence``), so the mean
    field of a block is ``block / (2 * length * band_weight)`` for omega and
    ``block / (length * band_weight)`` for the occurrence.

    Internally omega is kept as a difference array along ``r`` (the band's
    row crossings) and summed once per block read; :meth:`state` writes plain
    fields, so checkpoints do not depend on the representation. A block is
    held as its list of updates until they number a quarter of the lattice's
    sites, and only then as a lattice-sized array: short blocks (the first
    bands of a run, when blocks are one band long) cost ``O(band length)``
    too, and merging blocks is ``O(band length)`` per band amortised.
    """

    def __init__(self, scene, fields: Iterable[str], max_blocks: int = 16, band_weight: int = 1):
        if isinstance(scene, Scene):
            self.scene = scene
            self.shape = scene.shape
        else:
            self.scene = None
            self.shape = tuple(int(x) for x in scene)
        self.fields = tuple(fields)
        bad = [f for f in self.fields if f not in FIELDS]
        if bad:
            raise ValueError(f"fields must be among {', '.join(FIELDS)}; got {bad[0]!r}")
        self.max_blocks = int(max_blocks)
        if isinstance(band_weight, bool) or int(band_weight) != band_weight or band_weight < 1:
            raise ValueError(f"band_weight must be an integer >= 1, got {band_weight!r}")
        self.band_weight = int(band_weight)
        n_r, n_h = self.shape
        self._obs = {f: REGISTRY[f] for f in self.fields}
        self._store_shape = {f: o.store_shape(self.shape) for f, o in self._obs.items()}
        self.block_len = 1
        # a block held as updates becomes dense beyond this many of them
        self._dense_at = max(64, (n_r + 1) * n_h // 4)
        self.done = {f: [] for f in self.fields}   # complete blocks (internal form)
        self.cur = {f: _Sparse() for f in self.fields}
        self.cur_n = 0
        self.n_done = 0                             # bands in complete blocks
        self._cur_weight = 0                        # add_band weight since the last close
        self._geom = BandGeometry(self.scene) if self.scene is not None else None

    def _dense(self, f, block) -> np.ndarray:
        """A block as its (internal) array: a dense block itself, a sparse one summed."""
        return block.dense(self._store_shape[f]) if isinstance(block, _Sparse) else block

    def _cur_dense(self, f) -> np.ndarray:
        """The current block of ``f``, made dense (for whole-field additions)."""
        self.cur[f] = self._dense(f, self.cur[f])
        return self.cur[f]

    def _add_updates(self, f, pos, val) -> None:
        b = self.cur[f]
        if isinstance(b, _Sparse):
            b.add(pos, val)
            if b.count > self._dense_at:
                self._cur_dense(f)
        else:
            np.add.at(b.reshape(-1), pos, val)

    def _merge(self, f, a, b):
        """The sum of two blocks (in place in one of them when it is dense)."""
        if isinstance(a, _Sparse) and isinstance(b, _Sparse):
            a.extend(b)
            return self._dense(f, a) if a.count > self._dense_at else a
        if isinstance(a, _Sparse):
            return a.into(b)
        if isinstance(b, _Sparse):
            return b.into(a)
        a += b
        return a

    # --- adding ---------------------------------------------------------------------
    def add_band(self, sites: np.ndarray, weight: int = 1) -> None:
        """Add one band (or one tied end's share of it) with an integer weight.

        Parameters
        ----------
        sites : ndarray of int, shape (k, 2)
            The band's ``(r, h)`` sites in path order, split point first.
        weight : int
            Integer weight (exact, int64); the weights of one band must sum to
            ``band_weight`` before :meth:`close_band`.
        """
        if self._geom is None:
            raise ValueError("add_band needs the accumulator to be built from a Scene")
        if isinstance(weight, bool) or int(weight) != weight or weight < 1:
            raise ValueError(f"weight must be an integer >= 1, got {weight!r}")
        w = int(weight)
        sites = np.asarray(sites, dtype=np.int64)
        for f, obs in self._obs.items():
            up = obs.band_updates(self._geom, sites)
            if up is None:          # e.g. omega of a band that touches itself: the flood fill
                obs.add_dense(self._cur_dense(f), w * obs.band_field(self.scene, sites))
            else:
                pos, val = up
                self._add_updates(f, pos, w * val)
        self._cur_weight += w

    def add(self, name: str, where, value) -> None:
        """Add ``value`` at ``where`` (an index expression) to a field held as it is read (dense)."""
        if self._obs[name].difference:
            raise ValueError(f"{name} is added per band (add_band) or as a whole field "
                             "(add_field)")
        self._cur_dense(name)[where] += value

    def add_field(self, name: str, arr) -> None:
        """Add a whole field (``O(lattice)``; :meth:`add_band` is the fast way)."""
        self._obs[name].add_dense(self._cur_dense(name), np.asarray(arr, dtype=np.int64))

    def close_band(self) -> None:
        """End the current band (after its :meth:`add_band` calls)."""
        if self._cur_weight and self._cur_weight != self.band_weight:
            raise ValueError(f"the weights added for this band sum to {self._cur_weight}, "
                             f"not band_weight = {self.band_weight}")
        self._cur_weight = 0
        self.cur_n += 1
        if self.cur_n == self.block_len:
            for f in self.fields:
                self.done[f].append(self.cur[f])
                self.cur[f] = _Sparse()
            self.n_done += self.cur_n
            self.cur_n = 0
            if self.fields and len(self.done[self.fields[0]]) == 2 * self.max_blocks:
                for f in self.fields:
                    b = self.done[f]
                    # in place where dense: no new lattice-sized arrays
                    self.done[f] = [self._merge(f, b[2 * i], b[2 * i + 1])
                                    for i in range(self.max_blocks)]
                self.block_len *= 2

    # --- reading --------------------------------------------------------------------
    def _field(self, f, block) -> np.ndarray:
        return self._obs[f].to_field(self._dense(f, block))

    @property
    def fallback_fraction(self) -> float:
        """Fraction of bands so far whose omega was measured by the flood fill."""
        g = self._geom
        return g.fallbacks / g.bands if g is not None and g.bands else 0.0

    def blocks(self, name: str, skip_bands: int = 0):
        """Blocks of ``name`` from band ``skip_bands`` on (rounded up to a block boundary).

        Returns
        -------
        blocks : list of ndarray of int64, shape ``scene.shape``
            Weighted sums over each block's bands (see the class notes).
        lengths : list of int
            Bands per block. The block being filled is included with its own
            (shorter) length, so every band after the burn-in is used;
            estimators weight blocks by length.
        first_band : int
            The first band used.
        """
        first = -(-skip_bands // self.block_len)   # ceil: only whole blocks after burn-in
        bl = [self._field(name, b) for b in self.done[name][first:]]
        lens = [self.block_len] * len(bl)
        if self.cur_n and first * self.block_len <= self.n_done:
            bl.append(self._field(name, self.cur[name]))
            lens.append(self.cur_n)
        return bl, lens, min(first * self.block_len, self.n_done)

    # --- checkpoints ------------------------------------------------------------------
    def state(self) -> tuple[dict, dict]:
        """``(meta, arrays)``: JSON-ready numbers and plain int64 fields per block."""
        d = {"block_len": self.block_len, "cur_n": self.cur_n, "n_done": self.n_done,
             "max_blocks": self.max_blocks, "shape": list(self.shape), "fields": list(self.fields),
             "band_weight": self.band_weight}
        arrays = {}
        for f in self.fields:
            arrays[f"cur_{f}"] = self._field(f, self.cur[f])
            arrays[f"done_{f}"] = (np.stack([self._field(f, b) for b in self.done[f]])
                                   if self.done[f] else np.zeros((0,) + self.shape, dtype=np.int64))
        return d, arrays

    @classmethod
    def from_state(cls, d: dict, arrays: dict, scene: Scene | None = None) -> "BlockAccumulator":
        """Inverse of :meth:`state` (checkpoints without ``band_weight`` have weight 1).

        Parameters
        ----------
        d, arrays
            What :meth:`state` returned.
        scene : Scene, optional
            Needed to continue with :meth:`add_band`.
        """
        shape = tuple(int(x) for x in d["shape"])
        if scene is not None and tuple(scene.shape) != shape:
            raise ValueError(f"accumulator shape {shape} does not match the scene {scene.shape}")
        acc = cls(scene if scene is not None else shape, d["fields"], int(d["max_blocks"]),
                  band_weight=int(d.get("band_weight", 1)))
        acc.block_len, acc.cur_n, acc.n_done = (int(d[k]) for k in ("block_len", "cur_n",
                                                                      "n_done"))
        for f in acc.fields:
            acc.cur[f] = acc._internal(f, arrays[f"cur_{f}"])
            acc.done[f] = [acc._internal(f, b) for b in arrays[f"done_{f}"]]
        return acc

    def _internal(self, f, arr) -> np.ndarray:
        return self._obs[f].from_field(arr, self.shape)
