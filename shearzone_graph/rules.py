"""The model's rules, each defined once: stencils, cost rules, refresh rules, the strength rule.

Every module that needs one of these rules imports it from here: the graph and
the DAG engines (arc weights), :func:`~shearzone_graph.band.path_cost`, the
dynamics (refresh and redraw), the observables (knight moves) and the tests.
A rule is looked up by the name the :class:`~shearzone_graph.scene.Scene`
records; an unknown name is an error, never a silent fallback.

This module imports nothing from the package, so the scene can take its
choices from here.

Examples
--------
>>> cost_rule("arrival").weights(2.0, 4.0, 1.0)
4.0
>>> refresh_rule("nn").offsets.tolist()
[[1, 0], [-1, 0], [0, 1], [0, -1]]
>>> cost_rule("average")
Traceback (most recent call last):
...
ValueError: cost_rule must be one of 'midpoint', 'arrival'; got 'average'
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
import numpy as np

from ._numba_args import readonly
from ._jit import jit, numba_missing

__all__ = ["CostRule", "RefreshRule", "Stencil", "StrengthRule", "COST_RULES", "REFRESH_RULES",
           "STENCILS", "PATHS", "cost_rule", "refresh_rule", "stencil", "strength_rule",
           "KNIGHT_MOVES"]

#: Path variants: any stencil move, or only moves with dr <= 0 and dh >= 0.
PATHS = ("free", "directed")


def _unknown(kind: str, value, choices) -> ValueError:
    return ValueError(f"{kind} must be one of {', '.join(map(repr, choices))}; got {value!r}")


# --- stencils ---------------------------------------------------------------------------
_MOVES_8 = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))
#: Knight moves (length sqrt 5) of the 16-stencil; they cut the 8-stencil's angular bias.
KNIGHT_MOVES = ((1, 2), (2, 1), (-1, 2), (-2, 1), (1, -2), (2, -1), (-1, -2), (-2, -1))


@dataclass(frozen=True)
class Stencil:
    """The steps ``(dr, dh)`` a band may take.

    Attributes
    ----------
    size : int
        8 (nearest and next-nearest neighbours, the paper) or 16 (adds the
        knight moves).
    """

    size: int

    def moves(self, paths: str) -> np.ndarray:
        """Allowed steps as a ``(k, 2)`` int64 array, in the fixed order every rule uses.

        ``paths="directed"`` keeps only the moves of a directed polymer: never
        outward (``dr <= 0``), never down (``dh >= 0``).
        """
        if paths not in PATHS:
            raise _unknown("paths", paths, PATHS)
        moves = _MOVES_8 + (KNIGHT_MOVES if self.size == 16 else ())
        if paths == "directed":
            moves = tuple(m for m in moves if m[0] <= 0 and m[1] >= 0)
        return np.array(moves, dtype=np.int64)

    @staticmethod
    def is_knight(steps) -> np.ndarray:
        """Boolean mask of the knight moves among ``(k, 2)`` steps."""
        d = np.abs(np.asarray(steps))
        return (d.sum(axis=-1) == 3) & (d.max(axis=-1) == 2)


STENCILS = {8: Stencil(8), 16: Stencil(16)}


def stencil(size) -> Stencil:
    """The stencil of ``size`` (8 or 16)."""
    if isinstance(size, bool) or size not in STENCILS:
        raise ValueError(f"stencil must be 8 or 16, got {size!r}")
    return STENCILS[int(size)]


# --- cost rules -------------------------------------------------------------------------
@dataclass(frozen=True)
class CostRule:
    """How an arc's weight follows from the strengths of its two sites.

    Attributes
    ----------
    name : str
        ``"midpoint"``: ``(u_i/2 + u_j/2) dl`` (halved first, so strengths up to
        the float maximum cannot overflow the sum); ``"arrival"``: ``u_j dl``,
        i.e. ``S = sum u_i dl_i`` over the sites a band enters.
    tail_factor, head_factor : float
        The weight is ``(tail_factor u_i + head_factor u_j) dl``: engines that
        precompute per-site terms (the DAG sweeps) use these factors, so the
        expression is the same, operation for operation, everywhere.
    """

    name: str
    tail_factor: float
    head_factor: float

    def weights(self, u_tail, u_head, length):
        """Arc weights ``(tail_factor u_tail + head_factor u_head) * length``.

        Both rules commute exactly with scaling all strengths by a power of two.
        """
        if self.tail_factor == 0.0:
            return u_head * length
        return (self.tail_factor * u_tail + self.head_factor * u_head) * length


COST_RULES = {"midpoint": CostRule("midpoint", 0.5, 0.5),
              "arrival": CostRule("arrival", 0.0, 1.0)}


def cost_rule(name) -> CostRule:
    """The cost rule called ``name``; unknown names raise ``ValueError``."""
    if not isinstance(name, str) or name not in COST_RULES:
        raise _unknown("cost_rule", name, tuple(COST_RULES))
    return COST_RULES[name]


# --- refresh rules ----------------------------------------------------------------------
@dataclass(frozen=True)
class RefreshRule:
    """Which sites get new strengths after a band.

    Attributes
    ----------
    name : str
        ``"nn"``: the band and its nearest neighbours (the paper's);
        ``"path"``: the band only (the older model, no steady state);
        ``"nnn"``: the band with nearest and diagonal neighbours.
    offsets : ndarray, shape (k, 2)
        Neighbour offsets redrawn besides the band's own sites.
    """

    name: str
    offsets: np.ndarray = field(compare=False)

    def sites(self, scene, band_sites) -> np.ndarray:
        """Flat node numbers (sorted, unique) of the sites to redraw after ``band_sites``."""
        band_sites = np.ascontiguousarray(band_sites, dtype=np.int64).reshape(-1, 2)
        n_r, n_h = scene.shape
        k = _sites_kernel()
        if k is not None:
            return k(readonly(band_sites), readonly(self.offsets), n_r, n_h)
        allp = (np.concatenate([band_sites] + [band_sites + d for d in self.offsets])
                if len(self.offsets) else band_sites)
        ok = (allp[:, 0] >= 0) & (allp[:, 0] < n_r) & (allp[:, 1] >= 0) & (allp[:, 1] < n_h)
        return np.unique(allp[ok, 0] * n_h + allp[ok, 1])


@functools.lru_cache(maxsize=None)
def _sites_kernel():
    """:meth:`RefreshRule.sites` compiled (numba; the same sorted unique numbers), or None."""
    if numba_missing():
        return None

    @jit()
    def sites(band, offsets, n_r, n_h):
        # the candidates, then a two-pass counting sort (by h, then stably by r: node
        # order, O(candidates + n_r + n_h), no comparison sort), then the repeats dropped
        n, k = band.shape[0], offsets.shape[0]
        rh = np.empty((2, n * (k + 1)), dtype=np.int64)    # row 0: r, row 1: h
        m = 0
        for i in range(n):
            for j in range(-1, k):
                r = band[i, 0] + (offsets[j, 0] if j >= 0 else 0)
                h = band[i, 1] + (offsets[j, 1] if j >= 0 else 0)
                if 0 <= r < n_r and 0 <= h < n_h:
                    rh[0, m] = r
                    rh[1, m] = h
                    m += 1
        size = np.array([n_r, n_h])
        order = np.arange(m)
        nxt = np.empty(m, dtype=np.int64)
        for p in (1, 0):                     # by h, then stably by r
            key = rh[p]
            cnt = np.zeros(size[p] + 1, dtype=np.int64)
            for i in range(m):
                cnt[key[i] + 1] += 1
            for v in range(size[p]):
                cnt[v + 1] += cnt[v]
            for t in range(m):
                i = order[t]
                nxt[cnt[key[i]]] = i
                cnt[key[i]] += 1
            order, nxt = nxt, order
        a = np.empty(m, dtype=np.int64)
        for t in range(m):
            a[t] = rh[0, order[t]] * n_h + rh[1, order[t]]
        u = 0
        for i in range(m):
            if i == 0 or a[i] != a[i - 1]:
                a[u] = a[i]
                u += 1
        return a[:u].copy()

    return sites


def _offsets(rows) -> np.ndarray:
    a = np.array(rows, dtype=np.int64).reshape(-1, 2)
    a.setflags(write=False)
    return a


REFRESH_RULES = {
    "nn": RefreshRule("nn", _offsets([(1, 0), (-1, 0), (0, 1), (0, -1)])),
    "path": RefreshRule("path", _offsets([])),
    "nnn": RefreshRule("nnn", _offsets([(1, 0), (-1, 0), (0, 1), (0, -1),
                                        (1, 1), (1, -1), (-1, 1), (-1, -1)])),
}


def refresh_rule(name) -> RefreshRule:
    """The refresh rule called ``name``; unknown names raise ``ValueError``."""
    if not isinstance(name, str) or name not in REFRESH_RULES:
        raise _unknown("refresh", name, tuple(REFRESH_RULES))
    return REFRESH_RULES[name]


# --- the strength rule ------------------------------------------------------------------
@dataclass(frozen=True)
class StrengthRule:
    """``u = u_max (alpha + (1 - alpha) xi)``, ``xi`` uniform in [0, 1), ``u_max = r^2 (H - h)``.

    ``u_max`` is 0 on the surface and the axis: zero strengths are normal.
    """

    @staticmethod
    def u_max(shape, fill_height: int) -> np.ndarray:
        """``u_max[r, h] = r^2 (H - h)`` on a lattice of ``shape = (R_max + 1, H + 1)``."""
        r = np.arange(shape[0], dtype=np.float64)[:, None]
        h = np.arange(shape[1], dtype=np.float64)[None, :]
        return r * r * (fill_height - h)

    @staticmethod
    def from_xi(u_max, alpha: float, xi):
        """Strengths from uniform variates ``xi`` (any shape matching ``u_max``)."""
        return u_max * (alpha + (1.0 - alpha) * xi)


strength_rule = StrengthRule()
