"""The instantaneous shear band: a minimal-cost path from the split point to a target."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._typing import ArrayLike
from .rules import cost_rule
from .scene import Scene

__all__ = ["Band", "band_from_nodes", "path_cost"]


@dataclass(frozen=True)
class Band:
    """One instantaneous shear band.

    Parameters
    ----------
    sites : ndarray of int, shape (k, 2)
        ``(r, h)`` rows in path order, source ``(R_s, 0)`` first, target last.
    cost : float
        ``S``, the band's cost as reported by the engine that found it.
    kind : {"open", "closed"}
        ``open`` if it ends on the free surface, ``closed`` if on the axis
        (the corner ``(0, H)`` counts as the axis).
    end : tuple of int
        The target site where the band ends.
    touched_wall : bool
        Whether any site lies on the lattice's outer radius ``R_max``
        (free paths only; such bands may be cut by the finite lattice).
    engine : str
        Name of the engine that found it.
    tied_ends : tuple of (r, h)
        Every target whose final step from the band's exit site (its last
        non-target site) ties exactly with the band's own, in node order; the
        band's ``end`` is the first. ``(end,)`` when the final step is unique.
        Observables share the band's weight equally among them.
    """

    sites: np.ndarray
    cost: float
    kind: str
    end: tuple
    touched_wall: bool
    engine: str = ""
    tied_ends: tuple = ()

    def __post_init__(self):
        if not self.tied_ends:
            object.__setattr__(self, "tied_ends", (tuple(self.end),))

    @property
    def exit_site(self) -> tuple:
        """The band's last non-target site, from which every tied end is one step."""
        return (int(self.sites[-2, 0]), int(self.sites[-2, 1]))

    def with_end(self, end: tuple[int, int]) -> np.ndarray:
        """The band's sites with its final step into ``end`` (one of :attr:`tied_ends`).

        Parameters
        ----------
        end : tuple of int
            ``(r, h)``, one of :attr:`tied_ends`.

        Returns
        -------
        ndarray of int, shape (k, 2)
            A writable copy of :attr:`sites` with its last row replaced.
        """
        s = np.array(self.sites)
        s[-1] = end
        return s

    def __len__(self) -> int:
        return len(self.sites)


def band_from_nodes(scene: Scene, nodes, cost: float, engine: str, tied_ends=()) -> Band:
    """Build a :class:`Band` from flat node numbers (sink excluded)."""
    nodes = np.asarray(nodes, dtype=np.int64)
    if nodes.size < 2:
        raise RuntimeError(f"engine {engine!r} returned a path of {nodes.size} site(s): "
                           "no band from the split point to a target")
    r, h = scene.site(nodes)
    sites = np.column_stack([r, h]).astype(np.int64)
    end = (int(sites[-1, 0]), int(sites[-1, 1]))
    kind = "closed" if end[0] == 0 else "open"
    touched = bool(scene.paths == "free" and np.any(sites[:, 0] == scene.r_max))
    sites.setflags(write=False)
    return Band(sites=sites, cost=float(cost), kind=kind, end=end, touched_wall=touched,
                engine=engine, tied_ends=tuple(tied_ends))


def path_cost(scene: Scene, strength: np.ndarray, sites: ArrayLike) -> float:
    """Cost ``S`` of a site path, re-summed from the strengths under the scene's rule.

    Parameters
    ----------
    scene : Scene
        The lattice and its variant.
    strength : ndarray, shape ``scene.shape``
        Site strengths ``u[r, h]``.
    sites : array_like of int, shape (k, 2)
        ``(r, h)`` rows in path order.

    Returns
    -------
    float
        The sum over steps of the scene's cost rule (0 for fewer than two sites).
    """
    sites = np.asarray(sites, dtype=np.int64)
    if len(sites) < 2:
        return 0.0
    a, b = sites[:-1], sites[1:]
    d = b - a
    dl = np.sqrt((d ** 2).sum(axis=1).astype(np.float64))
    ua = strength[a[:, 0], a[:, 1]]
    ub = strength[b[:, 0], b[:, 1]]
    return float(np.sum(cost_rule(scene.cost_rule).weights(ua, ub, dl)))
