"""What a checkpoint of a run holds, and the check that it does: :func:`check_checkpoint`.

A checkpoint (:meth:`~shearzone_graph.state.BandState.checkpoint`, written by
:func:`~shearzone_graph.persist.write_checkpoint`) is a JSON document and a few numeric
arrays. :func:`~shearzone_graph.persist.read_checkpoint` verifies their checksums; this
module checks that what they say is one run, before any of it is used:

* every field is there, of its type, and no field is there that a run does not write;
* ``n`` is a count of bands, every per-band series holds ``n`` values of its kind and
  range, the engines' band counts sum to ``n``, and the timings are seconds;
* ``xi`` has the scene's shape and lies in [0, 1], so the strengths
  ``u_max (alpha + (1 - alpha) xi)`` lie in ``[alpha u_max, u_max]``; ``xi_sum`` is
  its sum over the non-target sites;
* the block accumulator's record agrees with ``n``: its blocks and bands add up, its
  arrays have the scene's shape and ``int64`` type, and each block sum lies between 0
  and what its bands can give.

A check that fails raises :class:`~shearzone_graph.persist.CheckpointError` with one
line naming the file and the field. Counts follow the package's one integer rule
(:func:`~shearzone_graph.options.check_count`: an integral float is taken, ``True`` is
not); arrays must have their exact kind and width (any byte order).
"""

from __future__ import annotations

import math
from numbers import Real

import numpy as np

from .observables.registry import field_names, observed
from .options import MAX_BANDS, RunOptions, check_count
from .persist import CHECKSUM, CheckpointError
from .scene import Scene

__all__ = ["check_checkpoint", "SERIES", "TIMINGS", "TIE_WEIGHT", "META_FIELDS"]

#: The per-band series every run records (the observables add to these).
SERIES = ("mean_xi", "cost", "end_r", "end_h", "open_share", "wall")
#: Integer weight of one band in the accumulated fields: divisible by every number of tied
#: ends that can occur (at most 10 targets are one step of the 16-stencil from a site).
TIE_WEIGHT = 2520
#: The timings a run keeps, in seconds.
TIMINGS = ("solve", "refresh", "observe")
#: The fields of a checkpoint's document (beside the format's own: ``format``,
#: ``format_version`` and the checksums).
META_FIELDS = ("version", "scene", "engine", "observe", "ties", "n", "seed", "rng_state",
               "timings", "series", "xi_sum", "engine_bands", "engine_identities", "acc")
_FORMAT_FIELDS = ("format", "format_version", CHECKSUM)
_ACC_FIELDS = ("block_len", "cur_n", "n_done", "max_blocks", "shape", "fields", "band_weight")
#: The most one band adds to a site of an accumulated field, in units of the band weight
#: (omega is accumulated as 2 omega).
_PER_BAND = {"omega": 2, "occurrence": 1}


class _Refused(Exception):
    """A field that is not what a checkpoint holds: ``(field, what is wrong)``."""


def _refuse(field: str, what: str):
    raise _Refused(field, what)


def _count(field: str, value, minimum: int = 0, maximum: int | None = MAX_BANDS) -> int:
    try:
        return check_count(field, value, minimum, maximum)
    except ValueError as exc:
        _refuse(field, str(exc).split(" ", 1)[1])


def _typed(field: str, value, kind, what: str):
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        _refuse(field, f"is {_show(value)}, not {what}")
    return value


def _show(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_checkpoint(meta: dict, arrays: dict, where: str = "checkpoint") -> None:
    """Check that a checkpoint's document and arrays describe one run (see the module notes).

    Parameters
    ----------
    meta : dict
        The document, as :func:`~shearzone_graph.persist.read_checkpoint` returns it.
    arrays : dict of str to ndarray
    where : str
        Names the file in the message (``checkpoint 'run.npz'``).

    Raises
    ------
    CheckpointError
        ``{where} is damaged: FIELD WHAT`` in one line.
    """
    try:
        _check(meta, arrays)
    except _Refused as exc:
        field, what = exc.args
        raise CheckpointError(f"{where} is damaged: {field} {what}") from None
    except (TypeError, KeyError, IndexError, AttributeError, ValueError,
            OverflowError) as exc:   # a value of a type no check above expects
        raise CheckpointError(f"{where} is damaged: {type(exc).__name__}: "
                              f"{_show(str(exc))}") from None


_IDENTITY_FIELDS = ("name", "distribution", "version", "package_version")


def _check_identities(ids) -> None:
    """``engine_identities``: engine name -> the :class:`EngineIdentity` record that made its
    bands (name, distribution, version, package version; the middle two may be null)."""
    _typed("engine_identities", ids, dict, "a record of engine identities")
    for name, rec in ids.items():
        where = f"engine_identities[{name!r}]"
        _typed(where, rec, dict, "an engine identity")
        if set(rec) != set(_IDENTITY_FIELDS):
            _refuse(where, f"has the fields {sorted(rec)}, not {list(_IDENTITY_FIELDS)}")
        for k in _IDENTITY_FIELDS:
            v = rec[k]
            if not (isinstance(v, str) or (v is None and k in ("distribution", "version"))):
                _refuse(f"{where}[{k!r}]", f"is {_show(v)}, not a name or version")
        if rec["name"] != name:
            _refuse(f"{where}['name']", f"is {_show(rec['name'])}, not {name!r}")


def _check(meta: dict, arrays: dict) -> None:
    _typed("the document", meta, dict, "a record")
    for k in META_FIELDS:
        if k not in meta:
            _refuse(k, "is missing")
    for k in meta:
        if k not in META_FIELDS and k not in _FORMAT_FIELDS:
            _refuse(repr(k), "is not a field of a checkpoint")
    _typed("version", meta["version"], str, "a version")
    try:
        scene = Scene.from_dict(_typed("scene", meta["scene"], dict, "a scene record"))
    except (KeyError, TypeError, ValueError) as exc:
        _refuse("scene", f"is not a scene ({type(exc).__name__}: {exc})")
    if not isinstance(meta["engine"], str) or not meta["engine"]:
        _refuse("engine", f"is {_show(meta['engine'])}, not an engine's name")
    observe = _typed("observe", meta["observe"], list, "a list of names")
    if not all(isinstance(o, str) for o in observe):
        _refuse("observe", f"is {_show(observe)}, not a list of names")
    try:
        opts = RunOptions(engine=meta["engine"], observe=observe, ties=meta["ties"])
    except ValueError as exc:
        _refuse("observe or ties", f"are not a run's ({exc})")
    n = _count("n", meta["n"])
    _check_seed(meta["seed"], meta["rng_state"])
    timings = _typed("timings", meta["timings"], dict, "a record of seconds")
    for k in TIMINGS:
        v = timings.get(k)
        if not isinstance(v, Real) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
            _refuse(f"timings[{k!r}]", "is missing" if k not in timings else
                    f"is {_show(v)}, not a number of seconds")
    for k in timings:
        if k not in TIMINGS:
            _refuse(f"timings[{k!r}]", "is not a timing a run keeps")
    _check_series(meta["series"], opts.observe, n, scene)
    engines = _typed("engine_bands", meta["engine_bands"], dict, "a record of band counts")
    counts = [_count(f"engine_bands[{k!r}]", v) for k, v in engines.items()]
    if sum(counts) != n:
        _refuse("engine_bands", f"count {sum(counts)} bands in all, n is {n}")
    _check_identities(meta["engine_identities"])
    xi = _array(arrays, "xi", "f", scene.shape)
    bad = ~(np.isfinite(xi) & (xi >= 0) & (xi <= 1))
    if bad.any():
        at = tuple(int(i) for i in np.argwhere(bad)[0])
        _refuse("xi", f"holds {float(xi[at])!r} at {at}, outside [0, 1]: the strengths would "
                "leave [alpha u_max, u_max]")
    live = ~scene.target_mask()
    xi_sum = meta["xi_sum"]
    if not isinstance(xi_sum, Real) or isinstance(xi_sum, bool) or not math.isfinite(xi_sum):
        _refuse("xi_sum", f"is {_show(xi_sum)}, not a number")
    n_live = int(live.sum())
    # a running sum: rounding errors grow with the bands, far below any change of one site
    tol = max(1e-9, 8 * np.finfo(float).eps * (n + 1)) * max(n_live, 1)
    if abs(xi_sum - float(np.sum(xi[live]))) > tol:
        _refuse("xi_sum", f"is {xi_sum!r}, not the sum of xi over the {n_live} non-target "
                "sites")
    _check_acc(meta["acc"], arrays, opts.observe, n, scene)


def _check_seed(seed, rng_state) -> None:
    _typed("seed", seed, dict, "a seed record")
    ent, key = seed.get("entropy"), seed.get("spawn_key")
    ents = ent if isinstance(ent, list) else [ent]
    if not ents or not all(isinstance(e, int) and not isinstance(e, bool) and e >= 0
                           for e in ents):
        _refuse("seed.entropy", f"is {_show(ent)}, not a seed")
    if not isinstance(key, list) or not all(isinstance(k, int) and not isinstance(k, bool)
                                            and k >= 0 for k in key):
        _refuse("seed.spawn_key", f"is {_show(key)}, not a spawn key")
    _typed("rng_state", rng_state, dict, "a generator's state")
    if rng_state.get("bit_generator") != "PCG64":
        _refuse("rng_state", f"is of {_show(rng_state.get('bit_generator'))}, not PCG64")
    try:
        np.random.default_rng(np.random.SeedSequence(ent, spawn_key=tuple(key))) \
            .bit_generator.state = rng_state
    except (TypeError, ValueError, KeyError, OverflowError) as exc:
        _refuse("rng_state", f"is not a PCG64 state ({type(exc).__name__}: {exc})")


def _check_series(series, observe: tuple, n: int, scene: Scene) -> None:
    _typed("series", series, dict, "a record of per-band series")
    keys = SERIES + tuple(k for o in observed(observe) for k in o.records)
    for k in keys:
        if k not in series:
            _refuse(f"series {k!r}", "is missing")
    for k in series:
        if k not in keys:
            _refuse(f"series {k!r}", f"is not one a run of observe={list(observe)} records")
    n_r, n_h = scene.shape
    # a band is a path through distinct sites, each in at most one arc as its tail and one
    # as its head, of weight at most u_max times the longest step: its cost is below this
    steps = np.sqrt((np.asarray(scene.moves, dtype=float) ** 2).sum(axis=1))
    top_cost = float(steps.max() * scene.u_max().sum()) * (1 + 1e-9)
    # (kind, lowest, highest) of each series' values
    ranges = {"mean_xi": ("f", 0.0, 1.0), "cost": ("f", 0.0, top_cost),
              "end_r": ("i", 0, n_r - 1), "end_h": ("i", 0, n_h - 1),
              "open_share": ("f", 0.0, 1.0), "wall": ("i", 0, 1),
              "length": ("i", 1, n_r * n_h)}
    for k in keys:
        values = _typed(f"series {k!r}", series[k], list, "a list")
        if len(values) != n:
            _refuse(f"series {k!r}", f"holds {len(values)} bands, n is {n}")
        if not values:
            continue
        kind, lo, hi = ranges.get(k, ("f", -math.inf, math.inf))
        try:
            a = np.asarray(values)
        except (ValueError, OverflowError):
            a = np.asarray([None])
        if a.ndim != 1 or a.dtype.kind not in ("iu" if kind == "i" else "iuf"):
            _refuse(f"series {k!r}", f"holds values that are not {'integers' if kind == 'i' else 'numbers'}")
        a = a.astype(float)
        bad = ~(np.isfinite(a) & (a >= lo - 1e-9) & (a <= hi + 1e-9))
        if bad.any():
            i = int(np.argmax(bad))
            _refuse(f"series {k!r}", f"holds {values[i]!r} at band {i}, outside [{lo}, {hi}]")


def _array(arrays: dict, name: str, kind: str, shape: tuple) -> np.ndarray:
    if name not in arrays:
        _refuse(f"array {name!r}", "is missing")
    a = arrays[name]
    want = {"f": "float64", "i": "int64"}[kind]
    if not isinstance(a, np.ndarray) or a.dtype.kind != kind or a.dtype.itemsize != 8:
        _refuse(f"array {name!r}", f"is {getattr(a, 'dtype', type(a).__name__)}, not {want}")
    if a.shape != tuple(shape):
        _refuse(f"array {name!r}", f"has shape {a.shape}, not {tuple(shape)}")
    return a


def _check_acc(acc, arrays: dict, observe: tuple, n: int, scene: Scene) -> None:
    _typed("acc", acc, dict, "an accumulator record")
    for k in _ACC_FIELDS:
        if k not in acc:
            _refuse(f"acc.{k}", "is missing")
    for k in acc:
        if k not in _ACC_FIELDS:
            _refuse(f"acc.{k}", "is not a field of the accumulator")
    shape = _typed("acc.shape", acc["shape"], list, "a shape")
    if len(shape) != 2 or [_count("acc.shape", x, 1, None) for x in shape] != list(scene.shape):
        _refuse("acc.shape", f"is {_show(shape)}, not the scene's {list(scene.shape)}")
    fields = field_names(observe)
    if acc["fields"] != list(fields):
        _refuse("acc.fields", f"are {_show(acc['fields'])}, not the {list(fields)} of "
                f"observe={list(observe)}")
    if _count("acc.band_weight", acc["band_weight"], 1, None) != TIE_WEIGHT:
        _refuse("acc.band_weight", f"is {_show(acc['band_weight'])}, not {TIE_WEIGHT}")
    max_blocks = _count("acc.max_blocks", acc["max_blocks"], 2, 10**4)
    block_len = _count("acc.block_len", acc["block_len"], 1)
    if block_len & (block_len - 1):
        _refuse("acc.block_len", f"is {block_len}, not a power of 2")
    cur_n = _count("acc.cur_n", acc["cur_n"], 0, block_len - 1)
    n_done = _count("acc.n_done", acc["n_done"])
    if n_done + cur_n != n:
        _refuse("acc.n_done", f"and acc.cur_n count {n_done} + {cur_n} bands, n is {n}")
    expected = {"xi"} | {f"{p}_{f}" for f in fields for p in ("cur", "done")}
    for name in sorted(set(arrays) - expected):
        _refuse(f"array {name!r}", f"is not one a run of observe={list(observe)} holds")
    if not fields:
        if block_len != 1 or cur_n:
            _refuse("acc.block_len", f"is {block_len} with cur_n {cur_n}: a run without "
                    "fields keeps blocks of one band")
        return
    for f in fields:
        done = arrays.get(f"done_{f}")
        k = done.shape[0] if isinstance(done, np.ndarray) and done.ndim == 3 else 0
        _array(arrays, f"done_{f}", "i", (k,) + scene.shape)
        if k * block_len != n_done:
            _refuse(f"array 'done_{f}'", f"holds {k} blocks of {block_len} bands, "
                    f"acc.n_done is {n_done}")
        if k >= 2 * max_blocks or (block_len > 1 and k < max_blocks):
            _refuse(f"array 'done_{f}'", f"holds {k} blocks of {block_len} bands, which "
                    f"max_blocks = {max_blocks} does not leave")
        cur = _array(arrays, f"cur_{f}", "i", scene.shape)
        top = _PER_BAND.get(f, math.inf) * TIE_WEIGHT
        for name, a, bands in ((f"cur_{f}", cur, cur_n), (f"done_{f}", done, block_len)):
            if a.size and (a.min() < 0 or a.max() > top * bands):
                _refuse(f"array {name!r}", f"holds {int(a.min() if a.min() < 0 else a.max())}"
                        f", outside [0, {top * bands}] for {bands} band"
                        f"{'' if bands == 1 else 's'} a block")
