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
from dataclasses import dataclass, field
from dataclasses import fields as dataclass_fields
from numbers import Integral, Real
from typing import TYPE_CHECKING

import numpy as np

from . import rules as _rules

if TYPE_CHECKING:  # pragma: no cover
    from ._typing import ArrayLike

__all__ = ["Scene", "SceneField", "SCENE_FIELDS", "SCENE_FIELD_NAMES", "SCENE_ALIASES",
           "add_scene_arguments", "scene_arguments", "STENCILS", "PATHS", "COST_RULES",
           "REFRESH_RULES"]

# The choices come from the rules themselves (one definition each).
PATHS = _rules.PATHS
COST_RULES = tuple(_rules.COST_RULES)
REFRESH_RULES = tuple(_rules.REFRESH_RULES)
STENCILS = tuple(_rules.STENCILS)


def _moves(stencil: int, paths: str) -> np.ndarray:
    return _rules.stencil(stencil).moves(paths)


#: Longest lattice side accepted (sites); beyond it even one row would not fit in memory.
MAX_LENGTH = 10**9


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral):
        # Accept integral floats (2.0) from TOML/CLI, refuse 2.5 or "2".
        if isinstance(value, Real) and not isinstance(value, bool) and float(value).is_integer():
            value = int(value)
        else:
            raise ValueError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {_short(value)}")
    if value > MAX_LENGTH:
        raise ValueError(f"{name} must be <= {MAX_LENGTH} (a lattice side in sites; no machine "
                         f"holds a longer one), got {_short(value)}")
    return value


def _short(value: int) -> str:
    """An integer for a message: its digits, or its size if it has very many."""
    return repr(value) if value.bit_length() < 200 else f"an integer of {value.bit_length()} bits"


def _check_choice(name: str, value, choices) -> str:
    # Strings only: ``value in choices`` on an array is ambiguous (or, for a
    # 0-d string array, true), and an array field makes the scene unhashable.
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}; got {value!r}")
    return str(value)


def _check_real(name: str, value, lo: float, hi: float) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite number in [{lo:g}, {hi:g}], got {value!r}")
    if not lo <= float(value) <= hi:
        raise ValueError(f"{name} must be in [{lo:g}, {hi:g}], got {value!r}")
    return float(value) + 0.0  # -0.0 -> 0.0: one canonical JSON, one run key


def _check_number_choice(name: str, value, choices) -> int:
    if isinstance(value, bool) or not isinstance(value, Real) or value not in choices:
        raise ValueError(f"{name} must be {' or '.join(map(str, choices))}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class SceneField:
    """One field of :class:`Scene`, declared once as data.

    The configuration files, ``Scene.from_dict``, the result store's columns,
    the CLI flags and :meth:`Scene.describe` are all generated from
    :data:`SCENE_FIELDS`, so a new field (a new variant) is added in one place.

    Attributes
    ----------
    name : str
        The field (and TOML key, store column, ``--flag-name``).
    kind : {"int", "real", "choice", "number_choice"}
        How a value is checked.
    help : str
        One line for ``--help``.
    default : object
        The default, or :data:`REQUIRED`.
    alias : str or None
        The paper's symbol, accepted as a spelling in TOML files.
    choices : tuple
        Allowed values (for the choice kinds).
    minimum, maximum : float or None
        Range of a number.
    column : {"INTEGER", "REAL", "TEXT"}
        SQL type of the field's column in the result store.
    label : str
        How :meth:`Scene.describe` prints the field: a format string with
        ``{v}`` (the value) and ``{ratio}`` (H / R_s).
    rank : int
        Place in that description (the paper's parameters first, then the
        path variant, then the other variants).
    metavar : str or None
        The value's name in ``--help``.
    free_only : bool
        Meaningful only for free paths (the directed lattice stops at R_s).
    """

    name: str
    kind: str
    help: str
    default: object
    alias: str | None = None
    choices: tuple = ()
    minimum: float | None = None
    maximum: float | None = None
    column: str = "INTEGER"
    label: str = "{v}"
    rank: int = 0
    metavar: str | None = None
    free_only: bool = False

    @property
    def flag(self) -> str:
        """The CLI flag, ``--split-radius`` for ``split_radius``."""
        return "--" + self.name.replace("_", "-")

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    def check(self, value):
        """``value`` validated and converted, or ``ValueError`` naming the field and value."""
        if value is None and self.default is None:
            return None
        if self.kind == "int":
            return _check_int(self.name, value, int(self.minimum))
        if self.kind == "real":
            return _check_real(self.name, value, self.minimum, self.maximum)
        if self.kind == "number_choice":
            return _check_number_choice(self.name, value, self.choices)
        return _check_choice(self.name, value, self.choices)

    def add_argument(self, parser) -> None:
        """Add this field's flag to an argparse parser or argument group."""
        convert = {"int": int, "real": float, "number_choice": int}.get(self.kind, str)
        metavar = self.metavar or ("{" + ",".join(map(str, self.choices)) + "}")
        text = self.help
        if not self.required and self.default is not None:
            text += f" (default {self.default})"
        parser.add_argument(self.flag, dest=self.name, type=convert, metavar=metavar,
                            default=None, help=text)


REQUIRED = object()  # marks a field without a default
_SPEC = "scene_field"


def _field(kind: str, help: str, default=REQUIRED, **spec):
    """A dataclass field of :class:`Scene` carrying its :class:`SceneField` description."""
    meta = {_SPEC: dict(kind=kind, help=help, default=default, **spec)}
    if default is REQUIRED:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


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

    # The fields, in order, each declared once: everything that lists the
    # scene's fields (files, store, CLI, descriptions) reads SCENE_FIELDS.
    split_radius: int = _field("int", "R_s, lattice units (>= 1)", alias="R_s", minimum=1,
                               label="R_s = {v}", rank=0, metavar="R_S")
    fill_height: int = _field("int", "H, lattice units (>= 1)", alias="H", minimum=1,
                              label="H = {v} (H/R_s = {ratio:.3g})", rank=1, metavar="H")
    disorder: float = _field("real", "alpha in [0, 1]; 1 = deterministic", 0.5, alias="alpha",
                             minimum=0.0, maximum=1.0, column="REAL", label="alpha = {v:g}", rank=2,
                             metavar="ALPHA")
    stencil: int = _field("number_choice", "moves", 8, choices=STENCILS, label="stencil {v}", rank=4)
    paths: str = _field("choice", "path variant", "free", choices=PATHS, column="TEXT",
                        label="{v} paths", rank=3)
    cost_rule: str = _field("choice", "arc weight rule", "midpoint", choices=COST_RULES,
                            column="TEXT", label="{v} cost", rank=5)
    refresh: str = _field("choice", "refresh rule", "nn", choices=REFRESH_RULES, column="TEXT",
                          label="refresh {v}", rank=6)
    margin: int | None = _field("int", "free paths: columns beyond R_s", None, minimum=1,
                                label="margin {v}", rank=7, metavar="N", free_only=True)
    outer_radius: int | None = _field("int", "free paths: outer wall radius instead of a margin",
                                      None, minimum=2, label="outer radius {v}", rank=8, metavar="R",
                                      free_only=True)
    _moves: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 - frozen dataclass
        for f in SCENE_FIELDS:
            set_(f.name, f.check(getattr(self, f.name)))
        if self.outer_radius is not None:
            o = self.outer_radius
            if o <= self.split_radius:
                raise ValueError(
                    f"outer_radius must be > split_radius ({self.split_radius}), got {o!r}")
            if self.margin is not None:
                raise ValueError("give margin or outer_radius, not both "
                                 f"(margin={self.margin!r}, outer_radius={o!r})")
        if self.paths == "directed":
            # one lattice, one scene: a directed lattice ends at R_s whatever these say, and a
            # second spelling of it would get another hash, another run key, another scene
            for f in SCENE_FIELDS:
                v = getattr(self, f.name)
                if f.free_only and v is not None:
                    raise ValueError(f"{f.name}={v!r} shapes the free lattice only: directed "
                                     "paths stop at r = R_s; drop it or use paths='free'")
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
        """Number of lattice sites, ``(R_max + 1) (H + 1)``."""
        return self.shape[0] * self.shape[1]

    @property
    def source(self) -> tuple[int, int]:
        """The split point ``(R_s, 0)`` where every band starts."""
        return (self.split_radius, 0)

    @property
    def moves(self) -> np.ndarray:
        """Allowed steps ``(dr, dh)`` as an ``(k, 2)`` integer array (read-only copy)."""
        return self._moves.copy()

    def node(self, r: ArrayLike, h: ArrayLike) -> np.ndarray:
        """Flat node number of site(s) ``(r, h)``.

        Parameters
        ----------
        r, h : array_like of int
            Radial and vertical lattice coordinates.

        Returns
        -------
        ndarray of int
            ``r (H + 1) + h``.
        """
        return np.asarray(r) * (self.fill_height + 1) + np.asarray(h)

    def site(self, node: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Site ``(r, h)`` of flat node number(s).

        Parameters
        ----------
        node : array_like of int
            Flat node numbers.

        Returns
        -------
        tuple of ndarray
            ``(r, h)``, the radial and vertical coordinates.
        """
        return np.divmod(np.asarray(node), self.fill_height + 1)

    def u_max(self) -> np.ndarray:
        """The strength scale ``u_max(r, h) = r^2 (H - h)`` on the lattice.

        Returns
        -------
        ndarray, shape ``shape``
            Indexed ``[r, h]``.
        """
        return _rules.strength_rule.u_max(self.shape, self.fill_height)

    def target_mask(self) -> np.ndarray:
        """Mark the absorbing targets: the surface ``h = H, r >= 1`` and the axis ``r = 0``.

        Returns
        -------
        ndarray of bool, shape ``shape``
            True on the targets, indexed ``[r, h]``.
        """
        m = np.zeros(self.shape, dtype=bool)
        m[0, :] = True
        m[:, -1] = True
        return m

    def fields(self) -> dict:
        """The fields' values by name.

        Returns
        -------
        dict
            In :data:`SCENE_FIELDS` order.
        """
        return {f.name: getattr(self, f.name) for f in SCENE_FIELDS}

    def to_dict(self) -> dict:
        """Canonical, JSON-ready parameters (the derived lattice included).

        Returns
        -------
        dict
            The fields in :data:`SCENE_FIELDS` order, then ``r_max``.
        """
        d = self.fields()
        d["r_max"] = self.r_max
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Scene:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : dict
            Field values by name (``r_max`` is derived, and ignored).

        Returns
        -------
        Scene

        Raises
        ------
        ValueError
            An unknown key (named in the message) or a bad value.
        """
        d = dict(d)
        d.pop("r_max", None)
        unknown = sorted(set(d) - set(SCENE_FIELD_NAMES))
        if unknown:
            raise ValueError(f"unknown scene field(s): {', '.join(unknown)}")
        return cls(**d)

    def replace(self, **changes) -> Scene:
        """A copy with some fields changed (and validated again).

        Parameters
        ----------
        **changes
            Field names and their new values.

        Returns
        -------
        Scene
            A new, validated scene.
        """
        d = self.fields()
        d.update(changes)
        return Scene(**d)

    def describe(self) -> str:
        """The scene in one line, as the CLI, the figures and sweep listings print it.

        Returns
        -------
        str
            The paper's three parameters, then the variants.

        Examples
        --------
        >>> Scene(split_radius=60, fill_height=30).describe()
        'R_s = 60, H = 30 (H/R_s = 0.5), alpha = 0.5; free paths, stencil 8, midpoint cost, refresh nn'
        """
        ratio = self.fill_height / self.split_radius
        parts = [f.label.format(v=getattr(self, f.name), ratio=ratio)
                 for f in sorted(SCENE_FIELDS, key=lambda f: f.rank)
                 if getattr(self, f.name) is not None]
        # the paper's three parameters, then the variants
        return ", ".join(parts[:3]) + "; " + ", ".join(parts[3:])


#: The scene's fields, in order (see :class:`SceneField`).
SCENE_FIELDS: tuple[SceneField, ...] = tuple(
    SceneField(f.name, **f.metadata[_SPEC]) for f in dataclass_fields(Scene) if _SPEC in f.metadata)
SCENE_FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in SCENE_FIELDS)
#: The paper's symbols accepted as spellings of field names (``R_s``, ``H``, ``alpha``).
SCENE_ALIASES: dict[str, str] = {f.alias: f.name for f in SCENE_FIELDS if f.alias}


def add_scene_arguments(parser) -> None:
    """Add one flag per scene field (``--split-radius`` ...) to an argparse parser or group.

    Every flag defaults to ``None`` ("not given"), so values from a file can
    stand; :func:`scene_arguments` collects what was given.

    Parameters
    ----------
    parser : argparse.ArgumentParser or argument group
    """
    for f in SCENE_FIELDS:
        f.add_argument(parser)


def scene_arguments(namespace) -> dict:
    """The scene fields of parsed arguments (``None`` where a flag was not given).

    Parameters
    ----------
    namespace : argparse.Namespace
        Parsed by a parser that :func:`add_scene_arguments` set up.

    Returns
    -------
    dict
        ``{field name: value or None}`` for every scene field.
    """
    return {f.name: getattr(namespace, f.name, None) for f in SCENE_FIELDS}
