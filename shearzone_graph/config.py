"""Configuration files: one scene (``shearzone run``) and sweep grids (``shearzone sweep``).

Both are TOML, read with the standard library's :mod:`tomllib`. Every error is
a :class:`ConfigError` (a ``ValueError``) whose message is one line naming the
field and the value, so the CLI can print it and exit with status 2.

Scene file (``shearzone run --config scene.toml``)::

    [scene]
    split_radius = 60        # or R_s
    fill_height = 30         # or H
    disorder = 0.5           # or alpha
    paths = "free"           # stencil, cost_rule, refresh, margin, outer_radius likewise

    [run]
    bands = 3000
    seed = 2007
    engine = "scipy"

Sweep grid (``shearzone sweep grid.toml``): one ``[sweep]`` table. Each axis
is a value, a list, or a range ``{start, stop, step}`` (``stop`` included
when the steps land on it) or ``{start, stop, num}`` (like ``numpy.linspace``)::

    [sweep]
    split_radius = [30, 60]
    height_ratio = {start = 0.2, stop = 1.0, step = 0.2}   # H = round(ratio * R_s)
    disorder = [0.43, 0.5]
    paths = "free"
    bands = 1000
    replicas = 2
    seed = 2007
    engine = "scipy"

The grid's points are the product of the axes in the fixed order of
:data:`GRID_AXES` (values in the order written), replicas innermost.
"""

from __future__ import annotations

import itertools
import math
import stat
import tomllib
from dataclasses import dataclass, field
from numbers import Integral, Real
from pathlib import Path
from typing import TYPE_CHECKING

from .scene import SCENE_ALIASES, SCENE_FIELD_NAMES, Scene
from .scene import SCENE_FIELDS as _SCENE_TABLE

if TYPE_CHECKING:  # pragma: no cover
    import os

__all__ = ["ConfigError", "RunConfig", "SweepGrid", "GridPoint", "load_toml", "run_config",
           "sweep_grid", "SCENE_FIELDS", "GRID_AXES", "DEFAULT_SEED", "DEFAULT_ENGINE"]

# Fixed so that ``shearzone run`` with no arguments prints the same numbers
# everywhere; a user who wants fresh entropy passes --seed.
DEFAULT_SEED = 2007
DEFAULT_ENGINE = "scipy"

# The scene's fields and their spellings come from the scene's one field table.
SCENE_FIELDS = SCENE_FIELD_NAMES
ALIASES = SCENE_ALIASES
RUN_FIELDS = ("bands", "seed", "engine")

# Grid axes in canonical order: the scene's fields, with ``height_ratio`` (which
# excludes ``fill_height``) beside ``fill_height``, then the run's length and engine.
_i = SCENE_FIELD_NAMES.index("fill_height") + 1
GRID_AXES = SCENE_FIELD_NAMES[:_i] + ("height_ratio",) + SCENE_FIELD_NAMES[_i:] + ("bands", "engine")
GRID_SCALARS = ("replicas", "seed", "store")
_INT_AXES = {f.name for f in _SCENE_TABLE if f.kind in ("int", "number_choice")} | {"bands"}
_FLOAT_AXES = {f.name for f in _SCENE_TABLE if f.kind == "real"} | {"height_ratio"}


class ConfigError(ValueError):
    """A configuration value is wrong; the message names the field and the value."""


# --- reading ----------------------------------------------------------------------------
# A scene or sweep file is a few lines; anything far larger is not one.
MAX_TOML_BYTES = 1_000_000
# A sweep of more runs than this is refused before any is planned (counted from its axes):
# planning and checking 10^5 runs alone takes seconds, and each run is a row of the store.
MAX_SWEEP_POINTS = 100_000
# The values one axis may take.
MAX_AXIS_VALUES = 100_000
# The scenes of a grid counted one by one for its estimate; beyond, a seeded sample of so many.
GRID_SAMPLE = 2000


def load_toml(path) -> dict:
    """Parse a TOML file; unreadable, oversized or malformed files raise :class:`ConfigError`."""
    p = Path(path)
    try:
        mode = p.stat().st_mode
        if not stat.S_ISREG(mode):
            # a device (/dev/zero) or a pipe has no size to trust, and a fifo blocks until
            # something writes to it: a scene or sweep file is a file
            kind = "a folder" if stat.S_ISDIR(mode) else "not a regular file (a device, a " \
                "pipe or a socket)"
            raise ConfigError(f"{str(p)!r} is {kind}; give a TOML file")
        with open(p, "rb") as fh:           # read with a bound: the size may have changed
            text = fh.read(MAX_TOML_BYTES + 1)
        if len(text) > MAX_TOML_BYTES:
            raise ConfigError(f"{str(p)!r} is more than {MAX_TOML_BYTES} bytes, more than a "
                              f"scene or sweep file can be (limit {MAX_TOML_BYTES})")
    except OSError as exc:
        raise ConfigError(f"cannot read {str(p)!r}: {exc.strerror or exc}") from None
    if text.startswith(b"\xef\xbb\xbf"):   # a UTF-8 byte-order mark (some editors write one)
        text = text[3:]
    try:
        return tomllib.loads(text.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{str(p)!r} is not UTF-8 text: {exc.reason}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{str(p)!r} is malformed TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{str(p)!r} is malformed TOML: nested too deeply") from None


def _canonical_names(table: dict, where: str) -> dict:
    out = {}
    for k, v in table.items():
        name = ALIASES.get(k, k)
        if name in out:
            raise ConfigError(f"{where}: {name} given twice (as {k!r} and another spelling)")
        out[name] = v
    return out


def _scene(fields: dict, where: str) -> Scene:
    try:
        return Scene(**fields)
    except TypeError as exc:  # a missing required field
        missing = [f.name for f in _SCENE_TABLE if f.required and f.name not in fields]
        raise ConfigError(f"{where}: missing {', '.join(missing)}" if missing
                          else f"{where}: {exc}") from None
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _count(name: str, value, where: str, minimum: int, maximum: int | None = None,
           why: str = "") -> int:
    """``value`` as an int by the package's one integer rule (:func:`options.check_count`:
    an integral float such as ``20.0`` is taken, ``2.5``, ``"10"`` and ``true`` are not), or
    a :class:`ConfigError` naming ``where``, the field and the value."""
    from .options import check_count

    try:
        return check_count(name, value, minimum, maximum)
    except ValueError as exc:
        text = str(exc)
        if why and "<=" in text:
            text = text.replace(f"<= {maximum},", f"<= {maximum} ({why}),")
        raise ConfigError(f"{where}: {text}") from None


def _check_seed(seed, where: str) -> int:
    return _count("seed", seed, where, 0)


def _check_bands(bands, where: str) -> int:
    from .state import MAX_BANDS

    return _count("bands", bands, where, 1, MAX_BANDS,
                  "days of work even on the smallest lattice")


def _check_engine(name, scene: Scene | None, where: str) -> str:
    """The engine's concrete name (``auto`` resolved for ``scene``); refusals name the engine."""
    from .engines import EngineUnavailable, available_engines, get_engine

    if scene is None:
        if name not in available_engines():
            raise ConfigError(f"{where}: engine must be one of "
                              f"{', '.join(map(repr, available_engines()))}; got {name!r}")
        return name
    try:
        eng = get_engine(name, scene)
        eng.check(scene)
    except EngineUnavailable as exc:
        raise ConfigError(f"{where}: {exc}") from None
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None
    return eng.name


# --- one run --------------------------------------------------------------------------
@dataclass(frozen=True)
class RunConfig:
    """A resolved run: the scene, its length, seed and engine, and where they came from."""

    scene: Scene
    bands: int
    seed: int
    engine: str
    sources: dict = field(default_factory=dict, compare=False)

    def to_dict(self) -> dict:
        return {"scene": self.scene.to_dict(), "bands": self.bands, "seed": self.seed,
                "engine": self.engine, "sources": self.sources}


def run_config(file: str | None = None, overrides: dict | None = None,
               defaults: dict | None = None,
               default_height_ratio: float | None = None) -> RunConfig:
    """Resolve a run: built-in ``defaults``, then the TOML ``file``, then ``overrides``.

    ``overrides`` holds the flags a user gave (``None`` values mean "not
    given"); scene fields and ``bands``/``seed``/``engine`` share one namespace.
    If no source gives ``fill_height`` and ``default_height_ratio`` is set,
    ``H = round(default_height_ratio * R_s)``.

    Examples
    --------
    >>> c = run_config(overrides={"split_radius": 20, "fill_height": 10, "bands": 100})
    >>> c.scene.split_radius, c.scene.disorder, c.bands, c.seed, c.engine
    (20, 0.5, 100, 2007, 'scipy')
    """
    values: dict = {"seed": DEFAULT_SEED, "engine": DEFAULT_ENGINE}
    values.update(defaults or {})
    sources = {"defaults": dict(values), "file": None, "flags": {}}
    if file is not None:
        doc = load_toml(file)
        where = str(file)
        unknown = sorted(set(doc) - {"scene", "run"})
        if unknown:
            raise ConfigError(f"{where}: unknown table(s) {', '.join(unknown)} "
                              "(expected [scene] and [run])")
        for name in ("scene", "run"):
            if name in doc and not isinstance(doc[name], dict):
                raise ConfigError(f"{where}: {name} must be a table [{name}], got {doc[name]!r}")
        scene_t = _canonical_names(doc.get("scene", {}), f"{where} [scene]")
        bad = sorted(set(scene_t) - set(SCENE_FIELDS))
        if bad:
            raise ConfigError(f"{where} [scene]: unknown field {bad[0]!r}")
        run_t = doc.get("run", {})
        bad = sorted(set(run_t) - set(RUN_FIELDS))
        if bad:
            raise ConfigError(f"{where} [run]: unknown field {bad[0]!r}")
        values.update(scene_t)
        values.update(run_t)
        sources["file"] = str(Path(file).resolve())
    given = {k: v for k, v in (overrides or {}).items() if v is not None}
    values.update(given)
    sources["flags"] = given
    if "fill_height" not in values and default_height_ratio is not None:
        rs = values.get("split_radius")
        # A bad R_s must be reported as such, not as a missing H: give H a
        # placeholder and let Scene refuse R_s.
        ok = isinstance(rs, Integral) and not isinstance(rs, bool) and rs >= 1
        values["fill_height"] = max(1, round(default_height_ratio * rs)) if ok else 1
    scene = _scene({k: values[k] for k in SCENE_FIELDS if k in values}, "scene")
    bands = _check_bands(values.get("bands", 1), "run")
    seed = _check_seed(values["seed"], "run")
    engine = _check_engine(values["engine"], scene, "run")
    return RunConfig(scene, bands, seed, engine, sources)


# --- sweep grids ------------------------------------------------------------------------
def _expand(name: str, spec, where: str) -> list:
    """A value, a list, or a range table, as a list of values."""
    if isinstance(spec, dict):
        keys = set(spec)
        if not ({"start", "stop"} <= keys and len(keys & {"step", "num"}) == 1
                and keys <= {"start", "stop", "step", "num"}):
            raise ConfigError(f"{where}: {name} range must be {{start, stop, step}} or "
                              f"{{start, stop, num}}, got {spec!r}")
        start, stop = spec["start"], spec["stop"]
        for k in ("start", "stop") + (("step",) if "step" in spec else ()):
            v = spec[k]
            if isinstance(v, bool) or not isinstance(v, Real) or not math.isfinite(v):
                raise ConfigError(f"{where}: {name}.{k} must be a number, got {v!r}")
        if "num" in spec:
            num = _count(f"{name}.num", spec["num"], where, 1, MAX_AXIS_VALUES)
            vals = [start + (stop - start) * i / (num - 1) for i in range(num)] if num > 1 \
                else [start]
        else:
            step = spec["step"]
            if step == 0 or (stop - start) * step < 0:
                raise ConfigError(f"{where}: {name}.step={step!r} does not lead from "
                                  f"{start!r} to {stop!r}")
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            if n > MAX_AXIS_VALUES:
                raise ConfigError(f"{where}: {name} range has {n} values (more than "
                                  f"{MAX_AXIS_VALUES})")
            vals = [start + i * step for i in range(n)]
        if name in _FLOAT_AXES:
            # 0.1 + 2 * 0.1 is 0.30000000000000004: round so that values (and
            # the hashes built from them) are what the user meant.
            vals = [round(float(v), 12) for v in vals]
        elif name in _INT_AXES:
            if not all(float(v).is_integer() for v in vals):
                raise ConfigError(f"{where}: {name} range gives non-integer values {vals!r}")
            vals = [int(v) for v in vals]
        else:
            raise ConfigError(f"{where}: {name} takes a value or a list, not a range")
        return vals
    if isinstance(spec, list):
        if not spec:
            raise ConfigError(f"{where}: {name} is an empty list")
        if len(spec) > MAX_AXIS_VALUES:
            raise ConfigError(f"{where}: {name} lists {len(spec)} values (more than "
                              f"{MAX_AXIS_VALUES})")
        if any(isinstance(v, (list, dict)) for v in spec):
            raise ConfigError(f"{where}: {name} must be a flat list of values, got {spec!r}")
        return list(spec)
    return [spec]


@dataclass(frozen=True)
class GridPoint:
    """One run of a sweep: a scene, its length and engine, and its place in the grid."""

    scene: Scene
    bands: int
    engine: str
    replica: int
    values: dict  # the grid values that made this point (height_ratio included)


@dataclass(frozen=True)
class SweepGrid:
    """A parsed sweep: axes in canonical order, replicas, root seed, store path."""

    axes: dict
    replicas: int
    seed: int
    store: str | None
    source: str | None = None

    @property
    def size(self) -> int:
        """The runs of the grid, counted from its axes without planning them (an upper
        bound: :meth:`points` keeps once the points two ratios round to alike)."""
        n = self.replicas
        for v in self.axes.values():
            n *= len(v)
        return n

    def _scene_at(self, vals: dict) -> Scene:
        fields = {k: v for k, v in vals.items() if k in SCENE_FIELDS}
        if "height_ratio" in vals:
            fields["fill_height"] = max(1, round(vals["height_ratio"] * fields["split_radius"]))
        return _scene(fields, f"{self.source or 'sweep'}: point {vals}")

    def scene_sample(self, limit: int = GRID_SAMPLE, seed: int = 0) -> tuple[list, int]:
        """``(scenes, count)``: the grid's scenes (its scene axes' product, without planning
        its runs), every one if there are at most ``limit``, else a seeded sample of
        ``limit`` of them; and how many there are."""
        names = [n for n in self.axes if n in SCENE_FIELDS or n == "height_ratio"]
        sizes = [len(self.axes[n]) for n in names]
        count = math.prod(sizes)
        if count <= limit:
            combos = itertools.product(*(self.axes[n] for n in names))
        else:
            import random

            rng = random.Random(seed)
            combos = []
            for _ in range(limit):   # a uniform index into the product, by its digits
                i, combo = rng.randrange(count), []
                for n, k in zip(reversed(names), reversed(sizes)):
                    i, j = divmod(i, k)
                    combo.append(self.axes[n][j])
                combos.append(tuple(reversed(combo)))
        return [self._scene_at(dict(zip(names, c))) for c in combos], count

    def engine_for(self, name: str, scene: Scene, vals: dict | None = None) -> str:
        """The concrete engine ``name`` runs ``scene`` with (``auto`` resolved), or a
        :class:`ConfigError` naming the point."""
        return _check_engine(name, scene, f"{self.source or 'sweep'}: point "
                                          f"{vals if vals is not None else scene.to_dict()}")

    def points(self) -> list[GridPoint]:
        """Every run, in canonical order (axes in :data:`GRID_AXES` order, replicas innermost).

        Points whose scene, length and engine coincide (two ratios rounding to
        the same ``H``) are kept once, at their first position.
        """
        names = list(self.axes)
        seen, out = set(), []
        for combo in itertools.product(*(self.axes[n] for n in names)):
            vals = dict(zip(names, combo))
            scene = self._scene_at(vals)
            bands = vals.get("bands", 1000)
            # 'auto' becomes a concrete name here, so that it enters the run's key.
            engine = self.engine_for(vals.get("engine", DEFAULT_ENGINE), scene, vals)
            ident = (scene, bands, engine)
            if ident in seen:
                continue
            seen.add(ident)
            for rep in range(self.replicas):
                out.append(GridPoint(scene, bands, engine, rep, vals))
        return out


def _check_axis(name: str, values: list, where: str) -> None:
    """Every value of a scene axis is a value of its field (one line naming the axis and
    the value), before any point is made of them."""
    fields = {f.name: f for f in _SCENE_TABLE}
    if name not in fields:
        return
    for v in values:
        try:
            fields[name].check(v)
        except ValueError as exc:
            raise ConfigError(f"{where}: the {name} axis: {exc}") from None


def sweep_grid(source: str | os.PathLike | dict, where: str | None = None,
               check_points: bool = True) -> SweepGrid:
    """Parse a sweep grid from a TOML path or an already-loaded dict, and validate every point.

    Parameters
    ----------
    source : str, Path or dict
        A TOML file with one ``[sweep]`` table, or that document as a dict.
    where : str, optional
        How the source is named in error messages (default: the path, or ``sweep``).
    check_points : bool
        Make every point's scene and engine here (False: when they are planned, after
        the grid's size and cost are weighed, as ``shearzone sweep`` does).

    Returns
    -------
    SweepGrid
        The axes in canonical order, replicas, root seed and store path.

    Raises
    ------
    ConfigError
        Naming the file, the field and the value, for anything it cannot honour.

    Examples
    --------
    >>> g = sweep_grid({"sweep": {"R_s": [20, 40], "height_ratio": {"start": 0.25,
    ...                 "stop": 0.5, "num": 2}, "bands": 100, "replicas": 2}})
    >>> [(p.scene.split_radius, p.scene.fill_height, p.replica) for p in g.points()][:3]
    [(20, 5, 0), (20, 5, 1), (20, 10, 0)]
    """
    if isinstance(source, dict):
        doc, where = source, where or "sweep"
    else:
        doc, where = load_toml(source), where or str(source)
    if set(doc) != {"sweep"} or not isinstance(doc["sweep"], dict):
        extra = sorted(set(doc) - {"sweep"})
        raise ConfigError(f"{where}: expected exactly one table [sweep]"
                          + (f", got {', '.join(extra)}" if extra else ""))
    t = _canonical_names(doc["sweep"], f"{where} [sweep]")
    where = f"{where} [sweep]"
    unknown = sorted(set(t) - set(GRID_AXES) - set(GRID_SCALARS))
    if unknown:
        raise ConfigError(f"{where}: unknown field {unknown[0]!r}")
    if "fill_height" in t and "height_ratio" in t:
        raise ConfigError(f"{where}: give fill_height or height_ratio, not both")
    for req in ("split_radius",):
        if req not in t:
            raise ConfigError(f"{where}: missing {req}")
    if "fill_height" not in t and "height_ratio" not in t:
        raise ConfigError(f"{where}: missing fill_height or height_ratio")
    axes = {name: _expand(name, t[name], where) for name in GRID_AXES if name in t}
    for name, values in axes.items():
        _check_axis(name, values, where)
    for v in axes.get("height_ratio", []):
        if isinstance(v, bool) or not isinstance(v, Real) or not v > 0:
            raise ConfigError(f"{where}: height_ratio must be a number > 0, got {v!r}")
    axes["bands"] = [_check_bands(b, where) for b in axes.get("bands", [1000])]
    reps = _count("replicas", t.get("replicas", 1), where, 1, MAX_SWEEP_POINTS,
                  "the most runs a sweep may have")
    seed = _check_seed(t.get("seed", DEFAULT_SEED), where)
    store = t.get("store")
    if store is not None and not isinstance(store, str):
        raise ConfigError(f"{where}: store must be a path string, got {store!r}")
    engines = axes.get("engine", [DEFAULT_ENGINE])
    axes["engine"] = [_check_engine(e, None, where) for e in engines]
    grid = SweepGrid(axes=axes, replicas=int(reps), seed=seed, store=store, source=where)
    if grid.size > MAX_SWEEP_POINTS:   # counted from the axes: nothing is planned
        raise ConfigError(f"{where}: the grid has {grid.size} runs "
                          f"({' x '.join(f'{k} {len(v)}' for k, v in axes.items())} x {reps} "
                          f"replicas), more than {MAX_SWEEP_POINTS}; split it into several "
                          "sweeps")
    if check_points:
        grid.points()  # validates every scene and engine before anything runs
    return grid
