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
    monkeypatch.setattr(registry, "_own_only", False)   # the plugin is the one under test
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


def test_an_entry_point_that_does_not_load_is_named(tmp_path, monkeypatch, caplog):
    site = tmp_path / "site"
    info = site / "broken_engine-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-engine\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[shearzone_graph.engines]\n"
                                           "broken = no_such_module_here:Engine\n"
                                           "scipy = no_such_module_here:Engine\n")
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    monkeypatch.setattr(registry, "_own_only", False)
    with caplog.at_level("WARNING", logger="shearzone_graph.engines"):
        registry.reload_plugins()
        assert "broken" in registry.registered()     # read lazily: listed until first used
        with pytest.raises(ValueError, match=r"engine 'broken' \(broken-engine 1.0\) cannot be "
                                             "used: importing .* raised ModuleNotFoundError"):
            registry.get_engine("broken")
        s = Scene(split_radius=6, fill_height=3)
        assert registry.fastest_engine(s) in ("incremental", "scipy")   # a broken plugin is skipped
        assert "broken" not in registry.registered() and "broken" not in registry.engines_for(s)
        with pytest.raises(ValueError, match="cannot be used"):
            registry.get_engine("broken")
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 2, lines                     # each reported once
    assert "'scipy'" in lines[0] and "ignored" in lines[0] and "broken-engine 1.0" in lines[0]
    assert "'broken' (broken-engine 1.0) is left out" in lines[1]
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
    # the shipped suite, as from an install (the whole of it: test_wheels.py with --full)
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           "--pyargs", "shearzone_graph.engine_suite",
                           "-k", "agree or hand_solved or free_le or real_sizes or tie"],
                          env=env, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert " passed" in proc.stdout and "failed" not in proc.stdout


# --- a plugin cannot break the host ---------------------------------------------------------
# Each: the plugin module's source and the entry point's attribute. The ranked ones declare
# speed_rank -1 so that "auto" would choose them first.
_RANKED = "speed_rank = {'free': -1, 'directed': -1}"
BROKEN_PLUGINS = {
    "ImportError": ("raise ImportError('needs libfoo.so')", "Engine"),
    "RuntimeError": ("raise RuntimeError('no GPU found')", "Engine"),
    "SystemExit": ("import sys\nsys.exit(3)", "Engine"),
    "missing-attribute": ("X = 1", "Engine"),
    "not-callable": ("Engine = 42", "Engine"),
    "unsupported-raises": (f"""
from shearzone_graph.engines import Engine as Base
class Engine(Base):
    name = 'bad'
    {_RANKED}
    @classmethod
    def unsupported(cls, scene):
        raise RuntimeError('capabilities unknown')
""", "Engine"),
    "speed_rank-raises": ("""
from shearzone_graph.engines import Engine as Base
class Meta(type):
    @property
    def speed_rank(cls):
        raise KeyError('rank')
class Engine(Base, metaclass=Meta):
    name = 'bad'
""", "Engine"),
    "constructor-raises": (f"""
from shearzone_graph.engines import Engine as Base
class Engine(Base):
    name = 'bad'
    {_RANKED}
    def __init__(self):
        raise OSError('device busy')
""", "Engine"),
}


def make_plugin(site: Path, module: str, source: str, entry_points: dict,
                dist: str = "bad-engine", version: str = "1.0") -> Path:
    """A distribution in ``site``: its module and a dist-info with the entry points."""
    site.mkdir(parents=True, exist_ok=True)
    (site / f"{module}.py").write_text(source)
    info = site / f"{dist.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text(
        "[shearzone_graph.engines]\n" + "".join(f"{k} = {v}\n" for k, v in entry_points.items()))
    return site


_HOST_CHECKS = r"""
import sys
from shearzone_graph import Scene, strength_field
from shearzone_graph.cli import main
from shearzone_graph.engines import engines_for, fastest_engine, get_engine, registered
from shearzone_graph.testing import conformance, engine_bands, random_cases
sys.path.insert(0, sys.argv[2])
from benchmarks.engines import engines_for_scene

status = main(["run", "--engine", "auto", "--split-radius", "6", "--bands", "12",
               "--replicas", "1", "--out", sys.argv[1], "--no-figure"])
assert status == 0, status
want, bad = sys.argv[3].split(","), sys.argv[4].split(",")
for paths in ("free", "directed"):
    s = Scene(split_radius=7, fill_height=4, paths=paths)
    assert engines_for(s) == [n for n in want if n != "dag" and n != "dag-numba"
                              or paths == "directed"], engines_for(s)
    assert fastest_engine(s) in want and get_engine("auto", s).name in want
    assert set(engine_bands(s, strength_field(s, rng=1))) == set(engines_for(s))
    assert engines_for_scene(s, 60) == engines_for(s)
assert conformance("scipy", random_cases(n=3, rng=1)).ok
assert not set(bad) & set(registered()), registered()
for name in bad:
    try:
        get_engine(name)
    except ValueError as exc:
        print("asked:", exc)
    else:
        raise AssertionError(f"the broken plugin {name} was served")
print("HOST OK")
"""


def _own_engines() -> list:
    s = Scene(split_radius=7, fill_height=4, paths="directed")
    return registry.engines_for(s)     # the conftest: the package's own engines


def _broken_site(site: Path) -> dict:
    """Every plugin of BROKEN_PLUGINS in ``site``, as ``bad-KIND`` of ``bad-engine-KIND 1.0``."""
    names = {}
    for i, (kind, (source, attr)) in enumerate(BROKEN_PLUGINS.items()):
        make_plugin(site, f"badplug{i}", source, {f"bad-{kind}": f"badplug{i}:{attr}"},
                    dist=f"bad-engine-{kind}")
        names[f"bad-{kind}"] = f"bad-engine-{kind} 1.0"
    return names


def test_a_plugin_that_fails_to_load_leaves_the_host_as_it_was(tmp_path):
    """Whatever loading a plugin raises (at import, at an attribute, at construction): it
    is reported once, in one line naming it, its distribution and version, and every
    command and list (auto, engines_for, the kit, the benchmarks) carries on without it."""
    names = _broken_site(tmp_path / "site")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path / "site"), str(REPO)])}
    env.pop(registry.TEST_ENGINE_ENV, None)
    proc = subprocess.run([sys.executable, "-c", _HOST_CHECKS, str(tmp_path / "o"), str(REPO),
                           ",".join(_own_engines()), ",".join(names)], env=env,
                          capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0 and "HOST OK" in proc.stdout, proc.stdout + proc.stderr[-3000:]
    assert "Traceback" not in proc.stderr, proc.stderr
    reports = [ln for ln in proc.stderr.splitlines() if "engine plugin" in ln]
    for name, dist in names.items():
        mine = [ln for ln in reports if f"{name!r} ({dist}) is left out" in ln]
        assert len(mine) == 1, (name, proc.stderr)
        assert f"asked: engine {name!r} ({dist}) cannot be used" in proc.stdout
    assert len(reports) == len(names), reports


def test_broken_and_shadowing_plugins_are_silent_under_q_and_spare_the_host_tests(tmp_path):
    """Every broken plugin at once and one named ``scipy``: ``-q`` prints nothing of them,
    the plain command says the shadow once, and the package's own engine tests pass."""
    site = tmp_path / "site"
    _broken_site(site)
    make_plugin(site, "shadow", "", {"scipy": "shadow:Engine"}, dist="shadow-engine")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(REPO)])}
    env.pop(registry.TEST_ENGINE_ENV, None)
    run = [sys.executable, "-m", "shearzone_graph.cli", "run", "--engine", "auto",
           "--split-radius", "6", "--bands", "24", "--no-figure"]
    # the workers of a pool read the same entry points: they report nothing again
    quiet = subprocess.run(run + ["--replicas", "2", "--jobs", "2", "--out", str(tmp_path / "q"),
                                  "-q"], env=env, capture_output=True, text=True, timeout=300)
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr
    loud = subprocess.run(run + ["--replicas", "1", "--out", str(tmp_path / "l")], env=env,
                          capture_output=True, text=True, timeout=300)
    assert loud.returncode == 0, loud.stderr
    reports = [ln for ln in loud.stderr.splitlines() if "engine plugin" in ln]
    assert [ln for ln in reports if "'scipy'" in ln] == [
        "shearzone: engine plugin 'scipy' (shadow:Engine, shadow-engine 1.0) is ignored: the "
        "name is taken"], reports
    assert len(reports) == len(set(reports)), reports
    tests = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            "-p", "no:randomly", "-n", "0",
                            "--pyargs", "shearzone_graph.engine_suite",
                            "-k", "hand_solved or brute_force and R1"],
                           env=env, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert tests.returncode == 0, tests.stdout[-3000:] + tests.stderr[-2000:]


SMALL_ONLY = """
from shearzone_graph.engines.scipy_engine import ScipyEngine

class SmallOnly(ScipyEngine):
    name = 'small-only'
    speed_rank = {}

    def compute(self, graph):
        if graph.n_nodes > 2000:
            raise MemoryError(f'cannot hold {graph.n_nodes} nodes')
        return super().compute(graph)
"""


def test_an_engine_that_fails_at_real_sizes_fails_the_suite_and_a_run_says_so_in_one_line(
        tmp_path):
    """The engine suite under the variable reaches the default scene (it fails such an
    engine), and ``shearzone run`` on it ends in one line naming the engine and what it
    raised, with status 1, from this process or from a pool's workers."""
    site = make_plugin(tmp_path / "site", "smallonly", SMALL_ONLY,
                       {"small-only": "smallonly:SmallOnly"}, dist="small-engine", version="0.3")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), str(REPO)]),
           registry.TEST_ENGINE_ENV: "small-only"}
    for extra in (["--replicas", "1"], ["--replicas", "2", "--jobs", "2"]):
        proc = subprocess.run([sys.executable, "-m", "shearzone_graph.cli", "run", "--engine",
                               "small-only", "--bands", "10", "--no-figure", "-q", "--out",
                               str(tmp_path / "o"), *extra], env=env, capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 1, proc.stderr
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert proc.stderr.startswith(
            "shearzone run: error: engine small-only (small-engine 0.3) failed at band 1 on a "
            "lattice of 2356 sites (76 x 31, R_s = 60, H = 30): MemoryError: cannot hold 2357 "
            "nodes"), proc.stderr
    tests = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                            "-p", "no:randomly", "-n", "0",
                            "--pyargs", "shearzone_graph.engine_suite",
                            "-k", "real_sizes or hand_solved"],
                           env=env, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert tests.returncode == 1, tests.stdout[-3000:]
    failed = {ln.split("::")[-1].split(" ")[0] for ln in tests.stdout.splitlines()
              if ln.startswith("FAILED")}
    assert failed and all(f.startswith("test_real_sizes") for f in failed), tests.stdout[-3000:]
    assert "passed" in tests.stdout.splitlines()[-1]          # the small lattices pass
