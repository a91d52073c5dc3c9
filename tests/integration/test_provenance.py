"""Results say which engine made them, and the store does not reuse another release's run silently.

A plugin engine is made in ``tmp_path`` as an installed distribution would be (its module and
a ``.dist-info`` with its entry point on ``sys.path``); installing another release of it is
another ``.dist-info`` with another version.
"""

from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

import numpy as np
import pytest

from shearzone_graph import Scene, Simulation
from shearzone_graph.cli import main
from shearzone_graph.engines import engine_identity, registry
from shearzone_graph.persist import CheckpointError
from shearzone_graph.store import SCHEMA_VERSION, ResultStore

ENGINE = """
from shearzone_graph.engines.scipy_engine import ScipyEngine

class Plain(ScipyEngine):
    name = 'plain'
    speed_rank = {}
"""


class Installed:
    """A plugin distribution ``plain-engine`` in a site folder, at a chosen version."""

    def __init__(self, site: Path, monkeypatch):
        self.site = site
        site.mkdir(parents=True)
        (site / "plainplug.py").write_text(ENGINE)
        monkeypatch.syspath_prepend(str(site))
        monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
        monkeypatch.setattr(registry, "_own_only", False)

    def install(self, version: str) -> None:
        for old in self.site.glob("plain_engine-*.dist-info"):
            shutil.rmtree(old)
        info = self.site / f"plain_engine-{version}.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: plain-engine\n"
                                       f"Version: {version}\n")
        (info / "entry_points.txt").write_text("[shearzone_graph.engines]\n"
                                               "plain = plainplug:Plain\n")
        registry.reload_plugins()


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    p = Installed(tmp_path / "site", monkeypatch)
    p.install("0.1.0")
    yield p
    monkeypatch.undo()
    registry.reload_plugins()


def test_results_and_checkpoints_name_the_engine_release(plugin, tmp_path, capsys):
    from shearzone_graph import __version__

    ident = engine_identity("plain")
    assert (ident.distribution, ident.version, ident.package_version) == (
        "plain-engine", "0.1.0", __version__)
    own = engine_identity("scipy")
    assert own.own and own.version == __version__
    ckpt = tmp_path / "run.zip"
    assert main(["run", "--engine", "plain", "--split-radius", "8", "--bands", "30", "--out",
                 str(tmp_path / "o"), "-q", "--no-figure", "--checkpoint", str(ckpt),
                 "--json", str(tmp_path / "n.json")]) == 0
    want = {"plain": {"name": "plain", "distribution": "plain-engine", "version": "0.1.0",
                      "package_version": __version__}}
    assert json.loads((tmp_path / "o" / "result.json").read_text())["engine_identities"] == want
    assert json.loads((tmp_path / "n.json").read_text())["engine_identities"] == want
    from shearzone_graph.persist import read_checkpoint

    assert read_checkpoint(ckpt)[0]["engine_identities"] == want
    # the same release continues; another one is refused in one line, naming both
    sim = Simulation.load(str(ckpt))
    assert sim.result().engine_identities == want
    plugin.install("0.2.0")
    with pytest.raises(CheckpointError, match=r"computed by engine plain \(plain-engine 0\.1\.0\)"
                                              r".*installed one is plain \(plain-engine 0\.2\.0\)"):
        Simulation.load(str(ckpt))
    capsys.readouterr()
    assert main(["run", "--engine", "plain", "--split-radius", "8", "--bands", "40", "--out",
                 str(tmp_path / "o"), "-q", "--no-figure", "--checkpoint", str(ckpt)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "plain-engine 0.1.0" in err and "0.2.0" in err
    # a package engine may take over a plugin's checkpoint (another engine, as before)
    assert Simulation.load(str(ckpt), engine="scipy").state.n == 30


def _grid(tmp_path: Path) -> Path:
    g = tmp_path / "grid.toml"
    g.write_text('[sweep]\nR_s = 8\nH = [3, 4]\nbands = 30\nreplicas = 1\nengine = "plain"\n'
                 'seed = 5\n')
    return g


def test_the_store_reruns_a_run_of_another_engine_release_unless_asked(plugin, tmp_path,
                                                                       capsys):
    grid, store = _grid(tmp_path), tmp_path / "s.sqlite"
    sweep = ["sweep", str(grid), "--store", str(store), "--jobs", "1"]
    assert main(sweep) == 0
    assert "2 runs planned, 0 stored, 2 to run" in capsys.readouterr().out
    assert main(sweep) == 0
    assert "2 runs planned, 2 stored, 0 to run" in capsys.readouterr().out
    with ResultStore(store, readonly=True) as st:
        t = st.table()
    assert set(t.engine_distribution) == {"plain-engine"} and set(t.engine_version) == {"0.1.0"}

    plugin.install("0.2.0")                      # a fixed release: its runs are other runs
    assert main(sweep + ["--dry-run"]) == 0
    out = capsys.readouterr().out
    assert out.count("rerun   ") == 2 and "2 runs planned: 0 stored, 2 made by another " \
        "release of the engine (plain-engine 0.1.0, this is plain-engine 0.2.0): rerun, 2 to " \
        "run" in out, out
    assert main(sweep + ["--reuse-other-engine-releases"]) == 0
    out = capsys.readouterr().out
    assert "2 stored, 2 made by another release of the engine (plain-engine 0.1.0, this is " \
           "plain-engine 0.2.0): reused, as asked, 0 to run" in out, out
    assert "skipped 2 (2 made by another release of the engine, reused as asked)" in out
    with ResultStore(store, readonly=True) as st:
        assert set(st.table().engine_version) == {"0.1.0"}          # kept, as asked
    assert main(sweep) == 0
    out = capsys.readouterr().out
    assert "0 stored, 2 made by another release of the engine" in out and ": rerun, 2 to run" \
        in out and "done 2 (2 made by another release of the engine, rerun)" in out, out
    with ResultStore(store, readonly=True) as st:
        t = st.table()
        assert len(t) == 2 and set(t.engine_version) == {"0.2.0"}   # replaced, not doubled
        assert st.integrity_check() == "ok"
        assert st.conn.execute("SELECT COUNT(DISTINCT key) FROM arrays").fetchone()[0] == 2
    assert main(sweep) == 0
    assert "2 runs planned, 2 stored, 0 to run" in capsys.readouterr().out


def _downgrade_to_schema_1(path: Path) -> None:
    """The file as schema 1 wrote it: no release columns, no base key."""
    c = sqlite3.connect(path)
    for col in ("engine_distribution", "engine_version", "base_key"):
        c.execute(f"ALTER TABLE runs DROP COLUMN {col}")
    c.execute("UPDATE schema SET version = 1")
    c.commit()
    c.close()


def test_a_schema_1_store_is_read_and_migrated(plugin, tmp_path, capsys):
    grid, store = _grid(tmp_path), tmp_path / "s.sqlite"
    sweep = ["sweep", str(grid), "--store", str(store), "--jobs", "1", "-q"]
    assert main(sweep) == 0
    with ResultStore(store, readonly=True) as st:
        keys = st.keys()
    # schema 1 keys held no release: an old store's keys are what the base keys are now
    c = sqlite3.connect(store)
    for (k, b) in c.execute("SELECT key, base_key FROM runs").fetchall():
        c.execute("UPDATE arrays SET key = ? WHERE key = ?", (b, k))
        c.execute("UPDATE runs SET key = ? WHERE key = ?", (b, k))
    c.commit()
    c.close()
    _downgrade_to_schema_1(store)
    with ResultStore(store, readonly=True) as st:      # read as it is, never written
        t = st.table()
        assert len(t) == 2 and t.engine_version.isna().all()
    assert sqlite3.connect(store).execute("SELECT version FROM schema").fetchone()[0] == 1
    # opened to write: migrated; the plugin's release was not recorded, so it is rerun
    capsys.readouterr()
    assert main(sweep[:-1]) == 0
    out = capsys.readouterr().out
    assert "2 made by another release of the engine (no release recorded, this is " \
           "plain-engine 0.1.0): rerun" in out, out
    with ResultStore(store, readonly=True) as st:
        assert len(st) == 2 and st.keys() == keys
        assert set(st.table().engine_version) == {"0.1.0"}
    row = sqlite3.connect(store).execute("SELECT version FROM schema").fetchone()
    assert row[0] == SCHEMA_VERSION == 2


def test_migration_fills_the_package_engines_release(tmp_path):
    from shearzone_graph import __version__, simulate
    from shearzone_graph.store import run_key

    s = Scene(split_radius=6, fill_height=3)
    res = simulate(s, bands=20, rng=1, progress=False)
    store = tmp_path / "s.sqlite"
    key = run_key(s, 20, res.seed, "scipy")
    with ResultStore(store) as st:
        st.put(key, res, {"bands": 20})
    _downgrade_to_schema_1(store)
    with ResultStore(store) as st:
        row = st.get(key)
        assert (row["engine_distribution"], row["engine_version"]) == ("shearzone-graph",
                                                                       __version__)
        assert st.base_keys() == {key: (key, "scipy", "shearzone-graph", __version__)}
        np.testing.assert_array_equal(row["arrays"]["costs"], res.costs)
