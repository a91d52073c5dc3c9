"""Checkpoints are data with a schema: a generator of damaged and tampered checkpoints.

A real checkpoint of a tiny run (blocks already merged, a block half full, every series
observed) is damaged byte by byte (bit flips at offsets across the file, cuts at several
places) and tampered with field by field: each key deleted, each series and array cut,
extended, retyped, negated, NaN'd and scaled, the counts changed, the options changed.
The tampered documents are written with their checksums made anew (a tamperer who knows the
format), so what refuses them is the schema check, not only the checksum.

Every generated case must be refused in one line naming the file, as a ``CheckpointError``,
before any work, with no warning, and the file must be left byte for byte. The clean
checkpoint resumes bit for bit like an uninterrupted run. ``--full`` flips and cuts at many
more offsets.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import warnings

import numpy as np
import pytest

from shearzone_graph import Scene, simulate
from shearzone_graph.dynamics import Simulation
from shearzone_graph.persist import CheckpointError

SCENE = Scene(split_radius=6, fill_height=3)
OBSERVE = ("omega", "occurrence", "ends", "costs", "lengths")
OPTS = {"observe": OBSERVE, "max_blocks": 2}
# 11 bands with max_blocks = 2: two done blocks of 4 bands, and 3 bands in the current block
FIRST, TOTAL, SEED = 11, 17, 3


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """The clean checkpoint's bytes, its document and arrays, and the uninterrupted run."""
    path = tmp_path_factory.mktemp("clean") / "clean.npz"
    sim = Simulation(SCENE, rng=SEED, **OPTS)
    sim.run(FIRST, checkpoint=str(path), progress=False)
    assert (sim.acc.block_len, sim.acc.cur_n, sim.acc.n_done) == (4, 3, 8)
    with np.load(path) as z:
        meta = json.loads(str(z["meta"]))
        arrays = {k: z[k] for k in z.files if k != "meta"}
    straight = simulate(SCENE, bands=TOTAL, rng=SEED, progress=False, **OPTS)
    return path.read_bytes(), meta, arrays, straight


def _write(path, doc: dict, arrays: dict, resign: bool = True, seal: bool = True) -> None:
    """Write ``doc`` and ``arrays`` as an archive, as they are (no field added): with the
    checksums made anew (``resign``) and the archive sealed as the package seals it."""
    from shearzone_graph import persist

    text = persist.document_text(doc, arrays) if resign and hasattr(persist, "document_text") \
        else json.dumps(doc)
    with open(path, "w+b") as fh:
        np.savez(fh, meta=np.array(text), **arrays)
        if seal and hasattr(persist, "_seal"):
            persist._seal(fh)


def _no_band(*_):
    raise AssertionError("a band was run from a refused checkpoint")


def _refused(path, *, expect: str | None = None, resume: bool = False) -> str:
    """Loading ``path`` (or resuming it, with ``resume``: the scene, seed and options asked
    for are checked too) is refused in one line naming it, before any band, with no warning;
    the file is left byte for byte."""
    from shearzone_graph import dynamics

    before = path.read_bytes()
    with warnings.catch_warnings(record=True) as caught, pytest.MonkeyPatch.context() as mp:
        warnings.simplefilter("always")
        mp.setattr(dynamics, "band_step", _no_band)
        with pytest.raises(ValueError if resume else CheckpointError) as exc:
            if resume:
                simulate(SCENE, bands=TOTAL, checkpoint=str(path), resume=True, progress=False,
                         **OPTS)
            else:
                Simulation.load(str(path))
    msg = str(exc.value)
    assert "\n" not in msg and str(path) in msg, msg
    assert not caught, [str(w.message) for w in caught]
    assert path.read_bytes() == before, "the checkpoint was changed"
    if expect is not None:
        assert expect in msg, msg
    return msg


def _same_run(a, b) -> None:
    """Two results of the same bands, bit for bit (timings apart)."""
    assert (a.bands, a.burn_in, a.block_len) == (b.bands, b.burn_in, b.block_len)
    for name in ("omega", "occurrence", "costs", "ends_r", "ends_h", "mean_xi"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert np.array_equal(a.per_band["lengths"], b.per_band["lengths"])
    assert a.m == b.m and a.m_err == b.m_err


# --- the clean checkpoint -------------------------------------------------------------------
def test_a_clean_checkpoint_resumes_bit_for_bit_like_an_uninterrupted_run(clean, tmp_path):
    data, _, _, straight = clean
    p = tmp_path / "c.npz"
    p.write_bytes(data)
    _same_run(simulate(SCENE, bands=TOTAL, rng=SEED, checkpoint=str(p), resume=True,
                       progress=False, **OPTS), straight)


# --- the generator ----------------------------------------------------------------------------
def _deleted(key):
    def f(doc, arrays):
        (arrays if key in arrays else doc).pop(key)
    return f


def _set(*where, value):
    """Set ``doc[where[0]][where[1]]... = value`` (``value(old)`` if callable)."""
    def f(doc, arrays):
        d = doc
        for k in where[:-1]:
            d = d[k]
        d[where[-1]] = value(d[where[-1]]) if callable(value) else value
    return f


def _series(key, how):
    def change(values):
        if how == "cut":
            return values[:-1]
        if how == "extend":
            return values + values[-1:]
        if how == "strings":
            return [str(v) for v in values]
        if how == "bools":
            return [bool(v) for v in values]
        if how == "nones":
            return [None] * len(values)
        if how == "negate":
            return [-v for v in values]
        if how == "nan":
            return [math.nan] + values[1:]
        if how == "scale":
            return [v * 1e300 for v in values]
        raise AssertionError(how)
    return _set("series", key, value=change)


def _array(key, how):
    def f(doc, arrays):
        a = arrays[key]
        if how == "cut":
            a = a[:-1]
        elif how == "extend":
            a = np.concatenate([a, a[-1:]]) if a.ndim == 3 else np.vstack([a, a[-1:]])
        elif how == "flat":
            a = a.reshape(-1)
        elif how in ("float32", "int32", "float64", "int64", "bool", "uint64", ">f8"):
            a = a.astype(how)
        elif how == "negate":
            a = -a
        elif how == "nan":
            a = a.astype(np.float64)
            a.reshape(-1)[-1] = np.nan
        elif how == "scale":
            a = a * (1e300 if a.dtype.kind == "f" else 10**12)
        elif how == "one_negative":
            a = a.copy()
            a[3, 1] = -a[3, 1]
        elif how == "one":
            a = a.copy()
            a.reshape(-1)[a.size // 2] += 1 if a.dtype.kind == "i" else 0.25
        else:
            raise AssertionError(how)
        arrays[key] = a
    return f


def _cases(meta: dict, arrays: dict) -> dict:
    """``{name: change(doc, arrays)}``: every tampering of the document and the arrays."""
    n = meta["n"]
    cases = {}
    for k in list(meta):
        cases[f"delete {k}"] = _deleted(k)
    for k in arrays:
        cases[f"delete array {k}"] = _deleted(k)
    for k in meta["series"]:
        cases[f"delete series {k}"] = _set("series", value=lambda s, k=k: {
            j: v for j, v in s.items() if j != k})
        for how in ("cut", "extend", "strings", "bools", "nones", "negate", "nan", "scale"):
            cases[f"series {k} {how}"] = _series(k, how)
    cases["series cut to 5 bands"] = _set("series", value=lambda s: {
        k: v[:5] for k, v in s.items()})
    cases["series extra"] = _set("series", "extra", value=[0.0] * n)
    cases["series not a record"] = _set("series", value=[1, 2])
    for k in arrays:
        for how in ("cut", "extend", "flat", "float32", "int32", "float64", "int64", "bool",
                    "uint64", "negate", "nan", "scale"):
            cases[f"array {k} {how}"] = _array(k, how)
    cases["array xi one site changed"] = _array("xi", "one")   # xi_sum tells
    cases["array extra"] = lambda doc, arrays: arrays.__setitem__("extra", np.zeros(3))
    for v in (-5, -1, n - 1, n + 1, 10**6, 10**12, 2**70, 2.5, str(n), True, None, math.nan,
              [n]):
        cases[f"n = {v!r}"] = _set("n", value=v)
    for k in ("solve", "refresh", "observe"):
        cases[f"delete timings {k}"] = _set("timings", value=lambda t, k=k: {
            j: v for j, v in t.items() if j != k})
        for v in (-1.0, math.nan, math.inf, "1", None, True):
            cases[f"timings {k} = {v!r}"] = _set("timings", k, value=v)
    cases["timings extra"] = _set("timings", "extra", value=0.0)
    for v in (lambda x: x + 1, lambda x: -x, lambda x: x * 1e300, math.nan, "1", None):
        cases[f"xi_sum {getattr(v, '__name__', v)!r} #{len(cases)}"] = _set("xi_sum", value=v)
    engine = meta["engine"]
    for v in (n + 1, n - 1, -1, 2.5, None):
        cases[f"engine_bands = {v!r}"] = _set("engine_bands", engine, value=v)
    cases["engine_bands extra"] = _set("engine_bands", "dag", value=1)
    for k in list(meta["acc"]):
        cases[f"delete acc.{k}"] = _set("acc", value=lambda a, k=k: {
            j: v for j, v in a.items() if j != k})
    for k, vs in {"block_len": (1, 2, 3, 8, 0, -4, 4.5), "cur_n": (0, 2, 4, -1, "3"),
                  "n_done": (4, 7, 9, 12, -8), "max_blocks": (1, 3, 4, 10**5, 2.5),
                  "band_weight": (1, 840, 2521, 0), "shape": ([4, 11], [11], [11, 4, 1], 44),
                  "fields": (["omega"], ["occurrence", "omega"], [], ["omega", "occurrence",
                                                                       "x"])}.items():
        for v in vs:
            cases[f"acc.{k} = {v!r}"] = _set("acc", k, value=v)
    cases["acc extra"] = _set("acc", "extra", value=1)
    for k, vs in {"split_radius": (7, 5, -1), "fill_height": (4,), "disorder": (2.0, 0.9),
                  "stencil": (16, 5), "paths": ("directed", "x")}.items():
        for v in vs:
            cases[f"scene.{k} = {v!r}"] = _set("scene", k, value=v)
    cases["scene not a record"] = _set("scene", value="scene")
    cases["observe without lengths"] = _set("observe", value=list(OBSERVE[:-1]))
    cases["observe without omega"] = _set("observe", value=list(OBSERVE[1:]))
    cases["observe unknown"] = _set("observe", value=list(OBSERVE) + ["x"])
    cases["observe a string"] = _set("observe", value="omega")
    for v in ("bogus", None, 1):
        cases[f"ties = {v!r}"] = _set("ties", value=v)
    for v in ("", None, 5):
        cases[f"engine = {v!r}"] = _set("engine", value=v)
    for v in (-1, "1", None, 1.5, [], [-1]):
        cases[f"seed.entropy = {v!r}"] = _set("seed", "entropy", value=v)
    for v in ("x", [-1], None, [1.5]):
        cases[f"seed.spawn_key = {v!r}"] = _set("seed", "spawn_key", value=v)
    cases["rng_state MT19937"] = _set("rng_state", "bit_generator", value="MT19937")
    cases["rng_state.state text"] = _set("rng_state", "state", "state", value="x")
    cases["rng_state.state negative"] = _set("rng_state", "state", "state", value=-1)
    cases["rng_state empty"] = _set("rng_state", value={})
    for v in (5, None):
        cases[f"version = {v!r}"] = _set("version", value=v)
    for v in ("other", None):
        cases[f"format = {v!r}"] = _set("format", value=v)
    for v in (0, 1, 3, "2", True, 2.0, None):
        cases[f"format_version = {v!r}"] = _set("format_version", value=v)
    cases["extra field"] = _set("evil", value=1)
    cases["document a list"] = lambda doc, arrays: (doc.clear(), doc.__setitem__(0, 0))
    return cases


def _tampered(meta, arrays, change):
    doc, arrs = copy.deepcopy(meta), {k: a.copy() for k, a in arrays.items()}
    change(doc, arrs)
    same = json.dumps(doc, sort_keys=True) == json.dumps(meta, sort_keys=True) and \
        set(arrs) == set(arrays) and all(
            arrs[k].dtype == arrays[k].dtype and np.array_equal(arrs[k], arrays[k])
            for k in arrays)
    return doc, arrs, same


def test_every_tampered_checkpoint_is_refused_in_one_line_before_any_work(clean, tmp_path):
    """Each field deleted, each series and array cut, extended, retyped, negated, NaN'd and
    scaled, the counts, options and records changed: all refused, checksums made anew."""
    _, meta, arrays, _ = clean
    cases = _cases({k: v for k, v in meta.items() if k != "sha256"}, arrays)
    assert len(cases) > 250
    tried, failed = 0, []
    for i, (name, change) in enumerate(cases.items()):
        doc, arrs, same = _tampered(meta, arrays, change)
        if same:   # e.g. an all-zero series negated: nothing was changed
            continue
        p = tmp_path / f"case{i}.npz"
        _write(p, doc, arrs)
        tried += 1
        try:
            _refused(p, resume=True)
        except BaseException as exc:   # noqa: BLE001 - collected, reported together
            failed.append(f"{name}: {type(exc).__name__}: {str(exc)[:300]}")
        p.unlink()
    assert not failed, f"{len(failed)} of {tried} cases not refused:\n" + "\n".join(failed)
    assert tried > 250


@pytest.mark.parametrize("change,field", [
    (_series("cost", "cut"), "series 'cost' holds 10 bands, n is 11"),
    (_set("n", value=-5), "n must be >= 0, got -5"),
    (_set("n", value=10**6), "holds 11 bands, n is 1000000"),
    (_array("xi", "negate"), "xi holds -"),
    (_array("xi", "scale"), "outside [0, 1]"),
    (_deleted("timings"), "timings is missing"),
    (_deleted("xi_sum"), "xi_sum is missing"),
    (_array("cur_omega", "cut"), "array 'cur_omega' has shape (10, 4), not (11, 4)"),
])
def test_an_edit_without_new_checksums_is_named_by_its_checksum(clean, tmp_path, change, field):
    """Edited in place (old checksums kept): the checksum names the record or the array; with
    the checksums made anew, the schema names the field."""
    _, meta, arrays, _ = clean
    doc, arrs, same = _tampered(meta, arrays, change)
    assert not same
    p = tmp_path / "stale.npz"
    _write(p, doc, arrs, resign=False)
    changed = [k for k in arrays if k in arrs and not (
        arrs[k].dtype == arrays[k].dtype and np.array_equal(arrs[k], arrays[k]))]
    _refused(p, expect=f"array {changed[0]!r} does not match" if changed else
             "its meta record does not match")
    _write(p, doc, arrs)
    _refused(p, expect=field, resume=True)


@pytest.mark.parametrize("record,expect", [
    (None, "record is missing"), ("x", "record is missing"), ({}, "array 'cur_occurrence' has no"),
    ({"meta": "0" * 64}, "has no checksum"), ("all but xi", "array 'xi' has no checksum"),
    ("one more", "array 'extra' is missing"), ("xi wrong", "array 'xi' does not match"),
    ("meta wrong", "its meta record does not match"),
])
def test_a_damaged_checksum_record_is_refused(clean, tmp_path, record, expect):
    from shearzone_graph.persist import document_text

    _, meta, arrays, _ = clean
    doc = dict(meta)
    good = json.loads(document_text(meta, arrays))["sha256"]
    named = {"all but xi": {k: v for k, v in good.items() if k != "xi"},
             "one more": {**good, "extra": "0" * 64}, "xi wrong": {**good, "xi": "0" * 64},
             "meta wrong": {**good, "meta": "0" * 64}}
    doc["sha256"] = named.get(record, record) if isinstance(record, str) else record
    if record is None:
        del doc["sha256"]
    p = tmp_path / "rec.npz"
    _write(p, doc, arrays, resign=False)
    _refused(p, expect=expect)


@pytest.mark.parametrize("key", ["xi", "cur_omega", "done_omega", "cur_occurrence",
                                 "done_occurrence"])
def test_an_edit_a_run_could_hold_is_refused_by_its_checksum(clean, tmp_path, key):
    """One count or variate changed within its range: only the checksum tells (with the
    checksums made anew, such an edit of the block sums is not seen: docs/limits.md)."""
    _, meta, arrays, _ = clean
    doc, arrs, same = _tampered(meta, arrays, _array(key, "one"))
    assert not same
    p = tmp_path / "one.npz"
    _write(p, doc, arrs, resign=False)
    _refused(p, expect=f"array {key!r} does not match its sha256 checksum")


def test_an_integral_float_count_is_the_count(clean, tmp_path):
    """The one integer rule (options.check_count) holds in a checkpoint too: ``n = 11.0``
    is 11 bands, and the run resumes bit for bit (as it does from big-endian arrays)."""
    _, meta, arrays, straight = clean
    doc = copy.deepcopy(meta)
    doc["n"] = float(doc["n"])
    doc["acc"]["block_len"] = 4.0
    arrays = {k: a.astype(a.dtype.newbyteorder(">")) for k, a in arrays.items()}
    p = tmp_path / "float.npz"
    _write(p, doc, arrays)
    _same_run(simulate(SCENE, bands=TOTAL, rng=SEED, checkpoint=str(p), resume=True,
                       progress=False, **OPTS), straight)


def _offsets(size: int, count: int) -> list:
    # spread over the file, with the zip headers, the end record and the seal among them
    picks = set(np.linspace(0, size - 1, count).astype(int).tolist())
    picks |= {0, 4, 10, 14, 18, 26, 30, size - 1, size - 40, size - 64 - 3, size - 64 - 30,
              size - 100, size - 110}
    return sorted(o for o in picks if 0 <= o < size)


@pytest.mark.slow
def test_every_flipped_bit_and_every_cut_is_refused(clean, tmp_path, full):
    """A bit flipped anywhere in the file (content, zip headers, timestamps, the seal) and a
    file cut anywhere: refused in one line, the file left as it is."""
    data = clean[0]
    size = len(data)
    failed = []
    flips = _offsets(size, 1500 if full else 40)
    cuts = _offsets(size, 400 if full else 16)
    p = tmp_path / "bad.npz"
    for off in flips:
        bad = bytearray(data)
        bad[off] ^= 1 << (off % 8)
        p.write_bytes(bytes(bad))
        try:
            _refused(p)
        except BaseException as exc:   # noqa: BLE001
            failed.append(f"flip at {off}: {type(exc).__name__}: {str(exc)[:200]}")
    for at in cuts:
        p.write_bytes(data[:at])
        try:
            _refused(p)
        except BaseException as exc:   # noqa: BLE001
            failed.append(f"cut at {at}: {type(exc).__name__}: {str(exc)[:200]}")
    p.write_bytes(data + b"\0")
    try:
        _refused(p)
    except BaseException as exc:   # noqa: BLE001
        failed.append(f"one byte appended: {type(exc).__name__}: {str(exc)[:200]}")
    assert not failed, f"{len(failed)} of {len(flips) + len(cuts) + 1}:\n" + "\n".join(failed)


# --- versions ---------------------------------------------------------------------------------
def test_a_checkpoint_of_format_version_1_is_refused_with_the_reason(clean, tmp_path):
    """Version 1 files had no checksums: refused, saying so, never changed (docs: cli.md,
    reproducibility.md)."""
    _, meta, arrays, _ = clean
    doc = {k: v for k, v in meta.items() if k != "sha256"}
    doc["format_version"] = 1
    p = tmp_path / "v1.npz"
    _write(p, doc, arrays, resign=False, seal=False)
    msg = _refused(p, expect="format_version 1, from before checkpoints carried checksums")
    assert "move it away" in msg
    del doc["format_version"]
    _write(p, doc, arrays, resign=False, seal=False)
    _refused(p, expect="has no format_version")


def test_a_checkpoint_without_its_seal_is_refused(clean, tmp_path):
    _, meta, arrays, _ = clean
    p = tmp_path / "unsealed.npz"
    _write(p, meta, arrays, seal=False)
    _refused(p, expect="has no seal")


# --- the CLI: the cases of the issue --------------------------------------------------------------
CLI_SCENE = ["--split-radius", "6", "--fill-height", "3"]


@pytest.fixture(scope="module")
def cli_clean(tmp_path_factory):
    from shearzone_graph.cli import main

    d = tmp_path_factory.mktemp("cli")
    p = d / "ck.npz"
    assert main(["run", *CLI_SCENE, "--bands", "30", "--checkpoint", str(p), "--out",
                 str(d / "o"), "-q", "--no-figure"]) == 0
    with np.load(p) as z:
        return json.loads(str(z["meta"])), {k: z[k] for k in z.files if k != "meta"}


@pytest.mark.parametrize("change,field", [
    (_set("series", value=lambda s: {k: v[:5] for k, v in s.items()}),
     "series 'mean_xi' holds 5 bands, n is 30"),
    (_set("n", value=-5), "n must be >= 0, got -5"),
    (_set("n", value=10**6), "series 'mean_xi' holds 30 bands, n is 1000000"),
    (_array("xi", "one_negative"), "xi holds -"),
    (_array("xi", "negate"), "xi holds -"),
    (_set("series", value=lambda s: {k: v for k, v in s.items() if k != "cost"}),
     "series 'cost' is missing"),
    (_deleted("timings"), "timings is missing"),
    (_deleted("xi_sum"), "xi_sum is missing"),
    (_array("cur_omega", "cut"), "array 'cur_omega' has shape (10, 4), not (11, 4)"),
    (_array("xi", "scale"), "outside [0, 1]"),
    (_set("observe", value=["omega"]), None),
], ids=["cut to 5 bands", "n=-5", "n=10**6", "one negative strength", "all negated",
        "no series", "no timings", "no xi_sum", "cur_omega cut", "strengths x 1e300",
        "observe omega"])
def test_the_cli_refuses_a_tampered_checkpoint_in_one_line_with_status_2(
        cli_clean, tmp_path, capsys, change, field):
    from shearzone_graph.cli import main

    meta, arrays = cli_clean
    doc, arrs, _ = _tampered(meta, arrays, change)
    if field is None:   # a run of other options: the schema follows (no lengths, no fields)
        doc["acc"]["fields"] = ["omega"]
        arrs = {k: a for k, a in arrs.items() if "occurrence" not in k}
    p = tmp_path / "t.npz"
    _write(p, doc, arrs)
    before = hashlib.sha256(p.read_bytes()).hexdigest()
    out = tmp_path / "o"
    capsys.readouterr()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        rc = main(["run", *CLI_SCENE, "--bands", "60", "--checkpoint", str(p), "--out",
                   str(out), "-q", "--no-figure"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("shearzone run: error: --checkpoint: ") and str(p) in err[0]
    assert field is None or field in err[0], err[0]
    if field is None:
        assert "observe=('omega',), not observe=('omega', 'occurrence', 'ends', 'costs')" \
            in err[0]
    assert not caught and hashlib.sha256(p.read_bytes()).hexdigest() == before
    assert not out.exists()


# --- any JSON value anywhere in the document ------------------------------------------------------
def _paths(doc, prefix=()):
    """Every place in the document a value sits (dict keys and list items, 3 deep at most)."""
    yield prefix
    if len(prefix) < 3:
        items = doc.items() if isinstance(doc, dict) else enumerate(doc[:3]) \
            if isinstance(doc, list) else ()
        for k, v in items:
            yield from _paths(v, prefix + (k,))


def test_any_json_value_anywhere_in_the_document_is_refused_or_loads(clean, tmp_path):
    """Hypothesis puts JSON values of every type anywhere in the document (checksums made
    anew): loading never raises anything but a one-line CheckpointError, never warns, and
    never changes the file."""
    from hypothesis import given, settings, strategies as st

    _, meta, arrays, _ = clean
    body = {k: v for k, v in meta.items() if k != "sha256"}
    places = [p for p in _paths(body) if p]
    json_values = st.recursive(
        st.none() | st.booleans() | st.integers(-2**70, 2**70) | st.floats() | st.text(max_size=5),
        lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner,
                                                                     max_size=3),
        max_leaves=6)
    p = tmp_path / "any.npz"

    @settings(max_examples=150, deadline=None, database=None)
    @given(where=st.sampled_from(places), value=json_values)
    def check(where, value):
        doc = copy.deepcopy(body)
        d = doc
        for k in where[:-1]:
            d = d[k]
        d[where[-1]] = value
        _write(p, doc, arrays)
        before = p.read_bytes()
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                Simulation.load(str(p))
            except CheckpointError as exc:
                assert "\n" not in str(exc) and str(p) in str(exc)
        assert not caught, [str(w.message) for w in caught]
        assert p.read_bytes() == before

    check()
