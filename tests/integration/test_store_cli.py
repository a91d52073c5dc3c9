"""The CLI on result stores and grid files: a foreign store, a malformed TOML file, the
export round trip, and a sweep killed with SIGKILL and resumed (a subprocess)."""

import hashlib
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import shearzone_graph
from shearzone_graph.cli import main
from shearzone_graph.config import sweep_grid
from shearzone_graph.store import ARRAY_FIELDS, ResultStore
from shearzone_graph.sweep import plan_sweep

REPO = Path(shearzone_graph.__file__).resolve().parents[1]


def _fingerprint(path: Path):
    """Bytes and modification time: what "left untouched" means."""
    st = path.stat()
    return hashlib.sha256(path.read_bytes()).hexdigest(), st.st_mtime_ns, st.st_size


def test_malformed_toml_from_the_cli_is_one_line_and_writes_nothing(tmp_path, capsys):
    p = tmp_path / "bad.toml"
    p.write_text("[scene\nR_s = 10\n")
    out = tmp_path / "out"
    assert main(["run", "--config", str(p), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "malformed TOML" in err
    assert not out.exists()
    assert main(["sweep", str(p), "--store", str(tmp_path / "s.sqlite")]) == 2
    assert not (tmp_path / "s.sqlite").exists()


def test_cli_reports_foreign_store(tmp_path, capsys):
    p = tmp_path / "other.sqlite"
    con = sqlite3.connect(p)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    before = _fingerprint(p)
    grid = tmp_path / "g.toml"
    grid.write_text("[sweep]\nR_s = 10\nH = 5\nbands = 20\n")
    assert main(["sweep", str(grid), "--store", str(p), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "another program" in err and "Traceback" not in err
    assert main(["export", str(p)]) == 2
    assert _fingerprint(p) == before


def test_export_round_trips_to_pandas(tmp_path, capsys):
    grid = tmp_path / "g.toml"
    grid.write_text("[sweep]\nR_s = [10, 12]\nheight_ratio = 0.5\nalpha = [0.0, 1.0]\n"
                    "bands = 60\nseed = 3\n")
    store = tmp_path / "s.sqlite"
    assert main(["sweep", str(grid), "--store", str(store), "--jobs", "1", "-q"]) == 0
    with ResultStore(store, readonly=True) as st:
        table = st.table()
    assert len(table) == 4
    assert main(["export", str(store), "--out", str(tmp_path / "t.csv"), "-q"]) == 0
    back = pd.read_csv(tmp_path / "t.csv")
    assert list(back.columns) == list(table.columns)
    pd.testing.assert_frame_equal(back, table, check_dtype=False)
    pytest.importorskip("pyarrow", reason="Parquet export needs pyarrow")
    assert main(["export", str(store), "--out", str(tmp_path / "t.parquet"), "-q"]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(tmp_path / "t.parquet"), table)


# --- SIGKILL mid-sweep, then resume ---------------------------------------------------------
KILL_GRID = """
[sweep]
R_s = [14, 16, 18]
height_ratio = [0.4, 0.6]
alpha = 0.5
bands = 200
replicas = 2
seed = 99
"""


def _count(store: Path) -> int:
    if not store.exists():
        return 0
    try:
        con = sqlite3.connect(f"{store.resolve().as_uri()}?mode=ro", uri=True, timeout=0.2)
        try:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:  # not created yet, or locked by the writer
        return 0


def _sweep_cmd(grid, store):
    return [sys.executable, "-m", "shearzone_graph.cli", "sweep", str(grid), "--store",
            str(store), "--jobs", "2", "-q"]


def test_sweep_survives_sigkill_and_resumes(tmp_path):
    grid = tmp_path / "kill.toml"
    grid.write_text(KILL_GRID)
    store = tmp_path / "kill.sqlite"
    planned = {s.key for s in plan_sweep(sweep_grid(grid))}
    assert len(planned) == 12
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    # Its own session, so that the kill takes the pool's workers too (as a batch
    # system or the OOM killer would) and leaves no orphans behind.
    proc = subprocess.Popen(_sweep_cmd(grid, store), env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while _count(store) < 2:
            assert proc.poll() is None, f"sweep ended before the kill: {proc.stderr.read()}"
            assert time.monotonic() < deadline, "sweep stored nothing within 60 s"
            time.sleep(0.01)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    partial = _count(store)
    assert 2 <= partial < 12, f"kill came too late to test anything ({partial} runs stored)"
    # the rerun and the uninterrupted sweep run in this process, on one worker: what they
    # store does not depend on the pool (tests/integration/test_sweep.py), and a rerun in a
    # new process after a kill is tests/integration/test_faults.py's
    assert main(_sweep_cmd(grid, store)[3:-3] + ["--jobs", "1", "-q"]) == 0
    with ResultStore(store) as st:
        assert st.integrity_check() == "ok"
        assert st.keys() == planned
        con = st.conn
        assert con.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM runs").fetchone() == (12, 12)
        per_run = con.execute("SELECT COUNT(*) FROM arrays GROUP BY key").fetchall()
        assert len(per_run) == 12 and {n for (n,) in per_run} == {len(ARRAY_FIELDS)}
        assert con.execute("SELECT COUNT(*) FROM arrays WHERE key NOT IN "
                           "(SELECT key FROM runs)").fetchone() == (0,)
    # the resumed runs are the runs an uninterrupted sweep stores
    fresh = tmp_path / "fresh.sqlite"
    assert main(_sweep_cmd(grid, fresh)[3:-3] + ["--jobs", "1", "-q"]) == 0
    with ResultStore(store) as a, ResultStore(fresh) as b:
        for k in planned:
            for name, arr in a.get(k)["arrays"].items():
                np.testing.assert_array_equal(arr, b.get(k)["arrays"][name])
