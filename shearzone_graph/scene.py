"""The scene: one validated configuration of the split-bottom lattice model.

A :class:`Scene` is the single description every other module starts from. It
holds the paper's three parameters (split radius ``R_s``, fill height ``H``,
disorder ``alpha``) and the model's open choices (the *variants* of
docs/model.md), and it derives the lattice that the configuration needs and
nothing more: ``directed`` paths never leave ``r <= R_s``, so their lattice
stops there; ``free`` paths get a margin beyond ``R_s`` (or a given wall).

Sites are indexed ``[r, h]`` with ``r = 0..R_max`` and ``h = 0..H``; the flat
node number of site ``(r, h)`` is ``r * (H + 1) + h`` (C order of the
``[r, h]`` array), so fields and node arrays convert by ``reshape``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from numbers import Integral, Real

import numpy as np

from . import rules as _rules

__all__ = ["Scene", "STENCILS", "PATHS", "COST_RULES", "REFRESH_RULES"]

# The choices come from the rules themselves (one definition each).
PATHS = _rules.PATHS
COST_RULES = tuple(_rules.COST_RULES)
REFRESH_RULES = tuple(_rules.REFRESH_RULES)
STENCILS = tuple(_rules.STENCILS)


def _moves(stencil: int, paths: str) -> np.ndarray:
    return _rules.stencil(stencil).moves(paths)


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral):
        # Accept integral floats (2.0) from TOML/CLI, refuse 2.5 or "2".
        if isinstance(value, Real) and not isinstance(value, bool) and float(value).is_integer():
            value = int(value)
        else:
            raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")
    return value


def _check_choice(name: str, value, choices) -> str:
    # Strings only: ``value in choices`` on an array is ambiguous (or, for a
    # 0-d string array, true), and an array field makes the scene unhashable.
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return str(value)


# Sizes beyond which a lattice would not fit the memory of a workstation; a
# refused scene names this limit instead of failing deep inside scipy.
MAX_SITES = 50_000_000


@dataclass(frozen=True)
class Scene:
    """One configuration of the split-bottom lattice model.

    Parameters
    ----------
    split_radius : int
        ``R_s``, radius of the rotating bottom disk in lattice units (>= 1).
    fill_height : int
        ``H``, filling height in lattice units (>= 1).
    disorder : float
        ``alpha`` in [0, 1]; strengths are uniform in ``[alpha u_max, u_max]``.
        ``alpha = 1`` is the deterministic lattice Unger model.
    stencil : {8, 16}
        Moves: 8 = nearest and next-nearest neighbours (the paper); 16 adds
        knight moves of length sqrt(5).
    paths : {"free", "directed"}
        ``free`` = any stencil move (first-passage percolation); ``directed``
        = only moves with dr <= 0 and dh >= 0 (a directed polymer).
    cost_rule : {"midpoint", "arrival"}
        Arc weight ``(u_i + u_j)/2 * dl`` or ``u_j * dl``.
    refresh : {"nn", "path", "nnn"}
        Sites redrawn after each band: band and nearest neighbours (the
        paper), band only, or band with nearest and diagonal neighbours.
    margin : int or None
        Free paths only: columns beyond ``R_s`` (default ``max(4, ceil(R_s/10),
        ceil(H/2))``, wide enough that at alpha = 0 the zone's outer tail,
        measured at R_s = 30, stays below omega = 0.005 at the wall). Ignored
        for directed paths.
    outer_radius : int or None
        Free paths only: an outer wall at ``r = outer_radius`` (>= R_s + 1)
        instead of a margin.

    Examples
    --------
    >>> s = Scene(split_radius=10, fill_height=6, disorder=0.5)
    >>> s.shape, s.source
    ((15, 7), (10, 0))
    >>> Scene(split_radius=10, fill_height=6, paths="directed").shape
    (11, 7)
    """

    split_radius: int
    fill_height: int
    disorder: float = 0.5
    stencil: int = 8
    paths: str = "free"
    cost_rule: str = "midpoint"
    refresh: str = "nn"
    margin: int | None = None
    outer_radius: int | None = None
    _moves: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen dataclass
        set_("split_radius", _check_int("split_radius", self.split_radius, 1))
        set_("fill_height", _check_int("fill_height", self.fill_height, 1))
        a = self.disorder
        if isinstance(a, bool) or not isinstance(a, Real) or not math.isfinite(float(a)):
            raise ValueError(f"disorder must be a finite number in [0, 1], got {a!r}")
        if not 0.0 <= float(a) <= 1.0:
            raise ValueError(f"disorder must be in [0, 1], got {a!r}")
        set_("disorder", float(a) + 0.0)  # -0.0 -> 0.0: one canonical JSON, one run key
        st = self.stencil
        if isinstance(st, bool) or not isinstance(st, Real) or st not in STENCILS:
            raise ValueError(f"stencil must be 8 or 16, got {st!r}")
        set_("stencil", int(st))
        set_("paths", _check_choice("paths", self.paths, PATHS))
        set_("cost_rule", _check_choice("cost_rule", self.cost_rule, COST_RULES))
        set_("refresh", _check_choice("refresh", self.refresh, REFRESH_RULES))
        if self.margin is not None:
            set_("margin", _check_int("margin", self.margin, 1))
        if self.outer_radius is not None:
            o = _check_int("outer_radius", self.outer_radius, 2)
            if o <= self.split_radius:
                raise ValueError(
                    f"outer_radius must be > split_radius ({self.split_radius}), got {o!r}")
            if self.margin is not None:
                raise ValueError("give margin or outer_radius, not both "
                                 f"(margin={self.margin!r}, outer_radius={o!r})")
            set_("outer_radius", o)
        n = self.shape[0] * self.shape[1]
        if n > MAX_SITES:
            raise ValueError(f"lattice of {n} sites exceeds the limit of {MAX_SITES} "
                             f"(split_radius={self.split_radius}, fill_height={self.fill_height}, "
                             f"margin={self.margin}, outer_radius={self.outer_radius})")
        set_("_moves", _moves(self.stencil, self.paths))

    # --- derived lattice -------------------------------------------------
    @property
    def r_max(self) -> int:
        """Largest radius on the lattice (the outer wall for free paths)."""
        if self.paths == "directed":
            return self.split_radius
        if self.outer_radius is not None:
            return self.outer_radius
        return self.split_radius + self.effective_margin

    @property
    def effective_margin(self) -> int:
        """Columns beyond ``R_s`` on a free lattice."""
        if self.margin is not None:
            return self.margin
        return max(4, math.ceil(self.split_radius / 10), math.ceil(self.fill_height / 2))

    @property
    def shape(self) -> tuple[int, int]:
        """Shape ``(R_max + 1, H + 1)`` of every ``[r, h]`` field."""
        return (self.r_max + 1, self.fill_height + 1)

    @property
    def n_sites(self) -> int:
        return self.shape[0] * self.shape[1]

    @property
    def source(self) -> tuple[int, int]:
        """The split point ``(R_s, 0)`` where every band starts."""
        return (self.split_radius, 0)

    @property
    def moves(self) -> np.ndarray:
        """Allowed steps ``(dr, dh)`` as an ``(k, 2)`` integer array (read-only copy)."""
        return self._moves.copy()

    def node(self, r, h):
        """Flat node number of site(s) ``(r, h)``."""
        return np.asarray(r) * (self.fill_height + 1) + np.asarray(h)

    def site(self, node):
        """Site ``(r, h)`` of flat node number(s)."""
        return np.divmod(np.asarray(node), self.fill_height + 1)

    def u_max(self) -> np.ndarray:
        """``u_max(r, h) = r^2 (H - h)`` on the lattice, indexed ``[r, h]``."""
        return _rules.strength_rule.u_max(self.shape, self.fill_height)

    def target_mask(self) -> np.ndarray:
        """Absorbing targets: the surface ``h = H, r >= 1`` and the axis ``r = 0``."""
        m = np.zeros(self.shape, dtype=bool)
        m[0, :] = True
        m[:, -1] = True
        return m

    def to_dict(self) -> dict:
        """Canonical, JSON-ready parameters (the derived lattice included)."""
        d = {k: v for k, v in asdict(self).items() if not k.startswith("_")}
        d["r_max"] = self.r_max
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "Scene":
        """Inverse of :meth:`to_dict`; unknown keys raise a ``ValueError`` naming them."""
        d = dict(d)
        d.pop("r_max", None)
        known = {"split_radius", "fill_height", "disorder", "stencil", "paths", "cost_rule",
                 "refresh", "margin", "outer_radius"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown scene field(s): {', '.join(unknown)}")
        return cls(**d)

    def replace(self, **changes) -> "Scene":
        """A copy with some fields changed (and validated again)."""
        d = {k: v for k, v in asdict(self).items() if not k.startswith("_")}
        d.update(changes)
        return Scene(**d)
