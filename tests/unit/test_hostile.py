"""Hostile input, fuzzed: every wrong scene field, broken strength arrays, bad TOML, bad stores.

Each gets a clear error (a ``ValueError`` subclass naming the field or the
limit), and nothing that existed before is lost or overwritten. The CLI's
answer to the same input (one line, exit status 2) is in tests/integration/.
"""

import hashlib
import json
import math
import shutil
import sqlite3
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from shearzone_graph import Scene, minimal_band, simulate, strength_field
from shearzone_graph.config import ConfigError, load_toml, run_config, sweep_grid
from shearzone_graph.store import ResultStore, StoreError, run_key

FIELDS = ("split_radius", "fill_height", "disorder", "stencil", "paths", "cost_rule", "refresh",
          "margin", "outer_radius")
CHOICES = {"stencil": (8, 16), "paths": ("free", "directed"), "cost_rule": ("midpoint", "arrival"),
           "refresh": ("nn", "path", "nnn")}

junk = st.one_of(
    st.none(), st.booleans(), st.integers(-10**40, 10**40), st.floats(allow_nan=True),
    st.complex_numbers(), st.text(max_size=8), st.binary(max_size=8),
    st.lists(st.integers(0, 20), max_size=3), st.dictionaries(st.text(max_size=2), st.integers()),
    st.fractions(), st.just(object()), st.just(np.array(8)), st.just(np.array([8, 16])),
    st.just(np.array("free")), st.just(np.float32("nan")), st.just(np.int64(5)),
    st.sampled_from(["free", "directed", "midpoint", "arrival", "nn", "nnn", "path", " free",
                     "FREE", "8"]))


@settings(max_examples=400, deadline=None)
@given(field=st.sampled_from(FIELDS), value=junk)
def test_every_scene_field_refuses_junk_clearly(field, value):
    kw = {"split_radius": 5, "fill_height": 3, field: value}
    try:
        s = Scene(**kw)
    except ValueError as exc:
        msg = str(exc)
        assert field in msg or "lattice of" in msg, msg
        assert "\n" not in msg and len(msg) < 2000
        return
    # accepted: then it is a valid, canonical, hashable scene that round-trips
    got = getattr(s, field)
    hash(s)
    d = s.to_dict()
    assert Scene.from_dict(json.loads(json.dumps(d))) == s
    if field in CHOICES:
        assert got in CHOICES[field] and type(got) in (int, str)
    elif field == "disorder":
        assert type(got) is float and 0.0 <= got <= 1.0 and math.copysign(1, got) == 1
    elif got is not None:
        assert type(got) is int and got >= 1


def test_scene_fixes_found_by_the_fuzzer():
    # arrays used to slip through the choice checks: ambiguous truth values,
    # or a 0-d string array that made the scene unhashable
    for field, value in (("paths", np.array("free")), ("stencil", np.array([8, 16])),
                         ("refresh", np.array(["nn"])), ("stencil", np.array(8))):
        with pytest.raises(ValueError, match=field):
            Scene(5, 3, **{field: value})
    # -0.0 and 0.0 are one scene and one run key
    a, b = Scene(5, 3, disorder=-0.0), Scene(5, 3, disorder=0.0)
    assert json.dumps(a.to_dict()) == json.dumps(b.to_dict())
    seed = {"entropy": 1, "spawn_key": [0]}
    assert run_key(a, 10, seed, "scipy") == run_key(b, 10, seed, "scipy")
    assert type(Scene(5, 3, paths=np.str_("directed")).paths) is str
    assert Scene(5, 3, disorder=Fraction(1, 2)).disorder == 0.5


# --- strength arrays -----------------------------------------------------------------------
SCENE = Scene(6, 4, 0.5)


@settings(max_examples=150, deadline=None)
@given(st.data())
def test_strength_with_nan_inf_or_negative_is_refused_naming_the_site(data):
    u = strength_field(SCENE, rng=data.draw(st.integers(0, 2**32 - 1)))
    r = data.draw(st.integers(0, SCENE.shape[0] - 1))
    h = data.draw(st.integers(0, SCENE.shape[1] - 1))
    bad = data.draw(st.sampled_from([np.nan, np.inf, -np.inf, -1e-300, -5.0]))
    u[r, h] = bad
    engine = data.draw(st.sampled_from(["scipy", "networkx", "auto"]))
    with pytest.raises(ValueError, match=rf"strength\[{r}, {h}\]"):
        minimal_band(SCENE, u, engine)


@settings(max_examples=150, deadline=None)
@given(hnp.arrays(dtype=hnp.array_dtypes(), shape=hnp.array_shapes(min_dims=0, max_dims=3,
                                                                      max_side=9)))
def test_strength_of_wrong_shape_or_dtype_is_refused(arr):
    ok_dtype = arr.dtype.kind in "biuf"
    try:
        b = minimal_band(SCENE, arr)
    except ValueError as exc:
        msg = str(exc)
        assert msg.startswith("strength")
        return
    # accepted only with the lattice shape, a real numeric dtype and valid values
    assert arr.shape == SCENE.shape and ok_dtype
    assert np.isfinite(b.cost)


def test_odd_strength_containers():
    u = strength_field(SCENE, rng=1)
    with pytest.raises(ValueError, match="masked"):
        minimal_band(SCENE, np.ma.masked_array(u, mask=u > 5))
    with pytest.raises(ValueError, match="numeric"):
        minimal_band(SCENE, u.astype("m8[s]"))
    with pytest.raises(ValueError, match="numeric"):
        minimal_band(SCENE, None)
    with pytest.raises(ValueError, match="lattice shape"):
        minimal_band(SCENE, u.T)
    assert minimal_band(SCENE, u.tolist()).cost == minimal_band(SCENE, u).cost


# --- TOML ----------------------------------------------------------------------------------
@settings(max_examples=150, deadline=None)
@given(st.one_of(st.binary(max_size=200), st.text(max_size=200).map(str.encode),
                 st.sampled_from([b"[scene]\nR_s = 10\nH = 5\n", b"[sweep]\nR_s = 10\nH = 5\n"]
                                 ).flatmap(lambda good: st.integers(0, len(good)).map(
                                     lambda i: good[:i] + b"\x00=[" + good[i:]))))
def test_malformed_toml_is_a_config_error(tmp_path_factory, raw):
    p = tmp_path_factory.mktemp("toml") / "bad.toml"
    p.write_bytes(raw)
    for load in (lambda: run_config(str(p)), lambda: sweep_grid(str(p))):
        try:
            load()
        except ConfigError as exc:
            assert "\n" not in str(exc)


def test_oversized_toml_is_read_or_refused(tmp_path):
    # a file with a few comments is read; 20 MB of them is refused by size, unread
    p = tmp_path / "big.toml"
    p.write_text("[scene]\nR_s = 10\nH = 5\n" + ("#" * 1000 + "\n") * 100)
    assert run_config(str(p)).scene.split_radius == 10
    p.write_text("[scene]\nR_s = 10\nH = 5\n" + ("#" * 1000 + "\n") * 20_000)
    with pytest.raises(ConfigError, match="bytes, more than"):
        run_config(str(p))
    # a range with too many values is refused by name
    p.write_text("[sweep]\nR_s = {start = 1, stop = 1000000, step = 1}\nH = 5\n")
    with pytest.raises(ConfigError, match="split_radius range has"):
        sweep_grid(str(p))


def test_deeply_nested_toml_is_a_config_error(tmp_path):
    p = tmp_path / "deep.toml"
    p.write_text("a = " + "[" * 5000 + "]" * 5000 + "\n")
    with pytest.raises(ConfigError):
        load_toml(str(p))


# --- stores --------------------------------------------------------------------------------
def fingerprint(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def good_store(tmp_path_factory):
    path = tmp_path_factory.mktemp("store") / "good.sqlite"
    res = simulate(Scene(10, 5), bands=60, rng=np.random.SeedSequence(3, spawn_key=(1, 0)),
                   progress=False)
    with ResultStore(path) as st:
        for i in range(3):
            st.put(f"{i:064d}", res, {"bands": 60})
    return path


@pytest.mark.parametrize("fraction", [0.001, 0.01, 0.1, 0.3, 0.5, 0.9])
def test_truncated_store_is_refused_or_intact(good_store, tmp_path, fraction):
    p = tmp_path / "cut.sqlite"
    shutil.copy(good_store, p)
    size = p.stat().st_size
    with open(p, "r+b") as fh:
        fh.truncate(max(1, int(size * fraction)))
    before = fingerprint(p)
    try:
        with ResultStore(p) as st:
            # opened: then what it holds must be intact
            assert st.integrity_check() == "ok"
            for k in st.keys():
                st.get(k)
    except StoreError as exc:
        assert "left untouched" in str(exc) or "cannot" in str(exc)
        assert fingerprint(p) == before


@settings(max_examples=40, deadline=None)
@given(raw=st.binary(min_size=1, max_size=600))
def test_random_bytes_are_not_a_store(tmp_path_factory, raw):
    p = tmp_path_factory.mktemp("junk") / "junk.sqlite"
    p.write_bytes(raw)
    with pytest.raises(StoreError):
        ResultStore(p)
    assert p.read_bytes() == raw


def test_store_locked_by_another_writer_is_refused_and_kept(good_store, tmp_path):
    p = tmp_path / "locked.sqlite"
    shutil.copy(good_store, p)
    other = sqlite3.connect(p, isolation_level=None)
    other.execute("BEGIN EXCLUSIVE")
    try:
        with pytest.raises(StoreError, match="locked"):
            ResultStore(p, timeout=0.2)
    finally:
        other.execute("ROLLBACK")
        other.close()
    with ResultStore(p) as st:
        assert len(st) == 3 and st.integrity_check() == "ok"


def test_store_write_locked_by_another_writer_is_a_store_error(good_store, tmp_path):
    p = tmp_path / "locked.sqlite"
    shutil.copy(good_store, p)
    res = simulate(Scene(10, 5), bands=20, rng=1, progress=False)
    with ResultStore(p, timeout=0.2) as st:
        other = sqlite3.connect(p, isolation_level=None)
        other.execute("BEGIN IMMEDIATE")
        try:
            with pytest.raises(StoreError, match="locked"):
                st.put("f" * 64, res, {"bands": 20})
        finally:
            other.execute("ROLLBACK")
            other.close()


# --- run options at the API boundary ---------------------------------------------------------
TINY = Scene(split_radius=4, fill_height=2)


def _valid_count(value, lo, hi):
    if isinstance(value, bool):
        return False
    if isinstance(value, (int, np.integer)):
        return lo <= int(value) <= hi
    if isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer():
        return lo <= int(value) <= hi
    return False


@settings(max_examples=60, deadline=None)
@given(field=st.sampled_from(["bands", "max_blocks"]), value=junk)
def test_simulate_refuses_junk_run_options_naming_the_field(field, value):
    """``bands=2.5`` ran 2 bands, ``"10"`` and ``True`` were taken, NaN said "cannot convert
    float NaN to integer", ``max_blocks=-3`` moved the burn-in: each is a ValueError naming
    the field now, and a valid value runs."""
    kw = {"bands": 3, field: value}
    lo, hi = (1, 5) if field == "bands" else (2, 10**4)
    if _valid_count(value, lo, hi):
        assert simulate(TINY, progress=False, rng=0, **kw).bands == (int(value) if field ==
                                                                      "bands" else 3)
        return
    if field == "bands" and _valid_count(value, 6, 10**9):
        return                                  # valid, but too long to run in a test
    with pytest.raises(ValueError, match=field):
        simulate(TINY, progress=False, rng=0, **kw)


def test_run_options_refused_at_every_entry_point():
    from shearzone_graph import Simulation, run_replicas

    for call, field in [(lambda: simulate(TINY, bands=10**30, progress=False), "bands"),
                        (lambda: Simulation(TINY, rng=0).run(2.5), "bands"),
                        (lambda: Simulation(TINY, rng=0).run_to(float("nan")), "bands"),
                        (lambda: Simulation(TINY, rng=0).run(2, checkpoint_every=-1),
                         "checkpoint_every"),
                        (lambda: Simulation(TINY, rng=0, max_blocks=1.5), "max_blocks"),
                        (lambda: simulate(TINY, bands=3, observe="omega"), "observe"),
                        (lambda: run_replicas(TINY, bands=3, replicas=0), "replicas"),
                        (lambda: run_replicas(TINY, bands=3, replicas=2, jobs=True), "jobs"),
                        (lambda: run_replicas(TINY, bands="3"), "bands")]:
        with pytest.raises(ValueError, match=field):
            call()


def test_resume_with_another_seed_is_refused(tmp_path):
    from shearzone_graph import Simulation

    ck = str(tmp_path / "ck.npz")
    sim = Simulation(TINY, rng=1)
    sim.run(10, progress=False)
    sim.save(ck)
    with pytest.raises(ValueError, match="another seed"):
        simulate(TINY, bands=20, rng=2, checkpoint=ck, resume=True, progress=False)
    # the same seed, or none, continues it
    assert simulate(TINY, bands=20, rng=1, checkpoint=ck, resume=True, progress=False).bands == 20
    assert simulate(TINY, bands=25, checkpoint=ck, resume=True, progress=False).bands == 25


def test_config_that_is_a_device_a_fifo_or_a_folder_is_refused_unread(tmp_path):
    """``run -c /dev/zero`` was OOM-killed (the size cap trusted st_size, 0 for a device), and
    a fifo with no writer blocks its reader: each is refused by its kind, before any read."""
    import os

    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    for path, words in [("/dev/zero", "not a regular file"), ("/dev/null", "not a regular file"),
                        (str(fifo), "not a regular file"), (str(tmp_path), "a folder")]:
        with pytest.raises(ConfigError, match=words):
            load_toml(path)
