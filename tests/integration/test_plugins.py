"""An engine from another distribution, found through its entry point (examples/engine_plugin).

The example's distribution is made visible as an installed one would be: its package on
``sys.path`` and a ``.dist-info`` folder with its ``entry_points.txt``. It must then be an
engine like the package's own (listed, served by ``minimal_band``, ``simulate``, the CLI's
``--engine`` and the sizing), pass the conformance kit, and, with ``SHEARZONE_TEST_ENGINE``,
run the package's engine tests.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from shearzone_graph import Scene, minimal_band, simulate, strength_field
from shearzone_graph.engines import registry

REPO = Path(__file__).resolve().parents[2]
PLUGIN = REPO / "examples" / "engine_plugin"


def _dist_info(where: Path) -> Path:
    """A ``.dist-info`` of the example, from its pyproject.toml (what pip would write)."""
    meta = tomllib.loads((PLUGIN / "pyproject.toml").read_text())
    proj = meta["project"]
    info = where / f"{proj['name'].replace('-', '_')}-{proj['version']}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {proj['name']}\n"
                                   f"Version: {proj['version']}\n")
    lines = []
    for group, eps in proj["entry-points"].items():
        lines.append(f"[{group}]")
        lines += [f"{k} = {v}" for k, v in eps.items()]
    (info / "entry_points.txt").write_text("\n".join(lines) + "\n")
    return where


@pytest.fixture
def plugin(tmp_path, monkeypatch):
    site = _dist_info(tmp_path / "site")
    monkeypatch.syspath_prepend(str(PLUGIN / "src"))
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    registry.reload_plugins()
    yield site
    monkeypatch.undo()
    registry.reload_plugins()


def test_the_entry_point_makes_an_engine(plugin, capsys):
    from shearzone_graph import sizing
    from shearzone_graph.cli import main
    from shearzone_graph.testing import conformance, random_cases

    assert "heapq" in registry.available_engines()
    rep = conformance("heapq", random_cases(n=40, rng=5))
    assert rep.ok and rep.n_cases == 40 and rep.worst_rel == 0.0
    s = Scene(split_radius=15, fill_height=8, disorder=0.0)
    u = strength_field(s, rng=2)
    a, b = minimal_band(s, u, "heapq"), minimal_band(s, u)
    assert np.array_equal(a.sites, b.sites) and a.cost == b.cost
    assert np.array_equal(simulate(s, bands=30, engine="heapq", rng=1, progress=False).costs,
                          simulate(s, bands=30, rng=1, progress=False).costs)
    # the sizing reads the memory the class declares; "auto" never picks an unranked engine
    assert sizing.estimate(s, "heapq").parts["engine"] > sizing.estimate(s, "scipy").parts["engine"]
    assert registry.fastest_engine(s) != "heapq"
    assert main(["run", "--help"]) == 0
    assert "heapq" in capsys.readouterr().out
    assert main(["run", "--split-radius", "8", "--bands", "20", "--engine", "heapq",
                 "--replicas", "1", "--out", str(plugin / "o"), "-q", "--no-figure"]) == 0


def test_an_entry_point_that_does_not_load_is_named(tmp_path, monkeypatch):
    site = tmp_path / "site"
    info = site / "broken_engine-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-engine\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[shearzone_graph.engines]\n"
                                           "broken = no_such_module_here:Engine\n"
                                           "scipy = no_such_module_here:Engine\n")
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    with pytest.warns(RuntimeWarning, match="'scipy'.*ignored"):
        registry.reload_plugins()
    assert "broken" in registry.registered()
    with pytest.raises(ValueError, match="engine 'broken' cannot be loaded"):
        registry.get_engine("broken")
    s = Scene(split_radius=6, fill_height=3)
    assert registry.fastest_engine(s) in ("incremental", "scipy")   # a broken plugin is skipped
    monkeypatch.undo()
    registry.reload_plugins()


def test_the_engine_tests_run_against_the_plugin(tmp_path):
    """``SHEARZONE_TEST_ENGINE=heapq``: the package's own engine tests, on the oracle and on
    the plugin only (as NETWORKX_TEST_BACKEND runs networkx's suite on a backend)."""
    site = _dist_info(tmp_path / "site")
    env = {**os.environ, "SHEARZONE_TEST_ENGINE": "heapq",
           "PYTHONPATH": os.pathsep.join([str(site), str(PLUGIN / "src"), str(REPO)])}
    probe = subprocess.run([sys.executable, "-c", "from shearzone_graph import Scene; "
                            "from shearzone_graph.engines import engines_for; "
                            "print(engines_for(Scene(split_radius=5, fill_height=3)))"],
                           env=env, capture_output=True, text=True)
    assert probe.stdout.strip() == "['heapq', 'scipy']", probe.stderr
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "-x", str(REPO / "tests" / "unit" / "test_engines.py"),
                           "-k", "agree or hand_solved or free_le"],
                          env=env, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert " passed" in proc.stdout
