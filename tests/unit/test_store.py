"""The SQLite result store: round trips, keys, refusing foreign files (the CLI on stores:
tests/integration/test_store_cli.py)."""

import hashlib
import os
import sqlite3
from pathlib import Path

import numpy as np
import pytest

import shearzone_graph
from shearzone_graph import Scene, simulate
from shearzone_graph.store import (ARRAY_FIELDS, SCHEMA_VERSION, ResultStore, StoreError,
                                   run_key)

REPO = Path(shearzone_graph.__file__).resolve().parents[1]
SEED = {"entropy": 7, "spawn_key": [1, 0]}


@pytest.fixture(scope="module")
def small_result():
    return simulate(Scene(12, 6, disorder=0.5), bands=150, rng=np.random.SeedSequence(7, spawn_key=(1, 0)),
                    progress=False)


def _fingerprint(path: Path):
    """Bytes and modification time: what "left untouched" means."""
    st = path.stat()
    return hashlib.sha256(path.read_bytes()).hexdigest(), st.st_mtime_ns, st.st_size


def test_put_get_round_trip(tmp_path, small_result):
    res = small_result
    key = run_key(res.scene, 150, res.seed, res.engine)
    with ResultStore(tmp_path / "s.sqlite") as st:
        assert st.put(key, res, {"bands": 150, "replica": 0}, wall_seconds=0.5)
        assert not st.put(key, res, {"bands": 150, "replica": 0})  # already there
        assert len(st) == 1 and key in st
        got = st.get(key)
        assert st.integrity_check() == "ok"
    for name in ARRAY_FIELDS:
        a = getattr(res, name)
        if a is not None:
            np.testing.assert_array_equal(got["arrays"][name], a)
            assert got["arrays"][name].dtype == np.asarray(a).dtype
    s = res.summary()
    for k in ("R_c", "R_c_err", "W", "W_err", "m", "m_err", "burn_in", "bands"):
        assert got[k] == pytest.approx(s[k], nan_ok=True) or (got[k] is None and s[k] != s[k])
    assert got["split_radius"] == 12 and got["fill_height"] == 6
    assert got["height_ratio"] == pytest.approx(0.5)
    assert got["result"]["seed"] == res.seed
    assert got["config"] == {"bands": 150, "replica": 0}


def test_key_is_canonical_and_sensitive():
    base = run_key(Scene(10, 5), 100, SEED, "scipy", "0.1.0")
    # dict order and integral floats do not change the scene's canonical form
    assert base == run_key(Scene(split_radius=10.0, fill_height=5), 100, SEED, "scipy", "0.1.0")
    changed = [run_key(Scene(10, 5, disorder=0.4), 100, SEED, "scipy", "0.1.0"),
               run_key(Scene(10, 5), 101, SEED, "scipy", "0.1.0"),
               run_key(Scene(10, 5), 100, {"entropy": 7, "spawn_key": [1, 1]}, "scipy", "0.1.0"),
               run_key(Scene(10, 5), 100, SEED, "networkx", "0.1.0"),
               run_key(Scene(10, 5), 100, SEED, "scipy", "0.2.0")]
    assert len({base, *changed}) == 6


def test_refuses_non_sqlite_file(tmp_path):
    p = tmp_path / "notes.sqlite"
    p.write_text("R_s,H\n60,30\n")
    before = _fingerprint(p)
    with pytest.raises(StoreError, match="not an SQLite database"):
        ResultStore(p)
    assert _fingerprint(p) == before


def test_refuses_other_programs_database(tmp_path):
    p = tmp_path / "other.sqlite"
    con = sqlite3.connect(p)
    con.execute("CREATE TABLE runs (key TEXT, x REAL)")
    con.execute("INSERT INTO runs VALUES ('a', 1.0)")
    con.commit()
    con.close()
    before = _fingerprint(p)
    with pytest.raises(StoreError, match="another program"):
        ResultStore(p)
    assert _fingerprint(p) == before
    assert sorted(os.listdir(tmp_path)) == ["other.sqlite"]  # no journal left behind


def test_refuses_newer_schema(tmp_path):
    p = tmp_path / "s.sqlite"
    ResultStore(p).close()
    con = sqlite3.connect(p)
    con.execute("UPDATE schema SET version = ?", (SCHEMA_VERSION + 1,))
    con.commit()
    con.close()
    before = _fingerprint(p)
    with pytest.raises(StoreError, match=f"schema version {SCHEMA_VERSION + 1}, newer"):
        ResultStore(p)
    assert _fingerprint(p) == before
