"""The engine suite from installed wheels: what an engine author without the checkout runs.

The package and the example plugins are built into wheels (``pip wheel --no-deps
--no-build-isolation``: nothing is downloaded), installed with pip into a fresh virtual
environment, and the engine suite shipped inside the package is run there under
``SHEARZONE_TEST_ENGINE``, from a folder outside the checkout and with the checkout off
``sys.path``. The environment reuses the dependencies of the running one (numpy, scipy,
pytest, ...) instead of downloading them: ``--system-site-packages`` where this interpreter
is a system one, else a ``.pth`` line naming this environment's site-packages (a plain path:
the ``.pth`` files there, an editable install of the checkout among them, are not run).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
#: The example plugins and the engine each registers.
PLUGINS = {"engine_plugin": "heapq", "engine_plugin_c": "csweep"}


def _run(argv, **kw):
    proc = subprocess.run([str(a) for a in argv], capture_output=True, text=True, **kw)
    assert proc.returncode == 0, (argv, proc.stdout[-3000:], proc.stderr[-3000:])
    return proc


def _copy_package(dst: Path) -> Path:
    """The package's sources alone (what an sdist holds), so the build leaves the checkout as
    it was."""
    dst.mkdir()
    for f in ("pyproject.toml", "README.md"):
        shutil.copy2(REPO / f, dst / f)
    shutil.copytree(REPO / "shearzone_graph", dst / "shearzone_graph",
                    ignore=shutil.ignore_patterns("__pycache__", "*.so", "*.nbi", "*.nbc"))
    return dst


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    pytest.importorskip("setuptools", reason="building the wheels without downloading needs "
                        "setuptools in this environment (the test extra)")
    tmp = tmp_path_factory.mktemp("wheels")
    wheels = tmp / "wheels"
    sources = [_copy_package(tmp / "src")]
    for name in PLUGINS:
        src = tmp / name
        shutil.copytree(REPO / "examples" / name, src,
                        ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info",
                                                      "*.so"))
        sources.append(src)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
          "--no-index", "-q", "-w", wheels, *sources], env=env, cwd=tmp)
    venv = tmp / "venv"
    in_venv = sys.prefix != sys.base_prefix
    _run([sys.executable, "-m", "venv", "--without-pip",
          *([] if in_venv else ["--system-site-packages"]), venv], env=env)
    py = venv / "bin" / "python"
    site = Path(_run([py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                     env=env).stdout.strip())
    if in_venv:   # this environment's dependencies, as a plain path (its .pth files not run)
        deps = {sysconfig.get_paths()["purelib"], sysconfig.get_paths()["platlib"]}
        (site / "_outer_dependencies.pth").write_text("\n".join(sorted(deps)) + "\n")
    _run([sys.executable, "-m", "pip", "--python", py, "install", "-q", "--no-deps",
          "--no-index", *sorted(wheels.glob("*.whl"))], env=env)
    work = tmp / "elsewhere"
    work.mkdir()
    return py, env, work


def test_the_wheels_install_the_package_and_the_plugins_outside_the_checkout(installed):
    py, env, work = installed
    probe = _run([py, "-c", "import sys, shearzone_graph, shearzone_graph.engine_suite; "
                  "from shearzone_graph.engines import registered, engine_identity; "
                  "print(shearzone_graph.__file__); print(registered()); "
                  "print([engine_identity(n).describe() for n in ('heapq', 'csweep')]); "
                  "print('\\n'.join(sys.path))"], env=env, cwd=work).stdout.splitlines()
    assert Path(probe[0]).is_relative_to(py.parents[1]), probe[0]
    assert "'heapq'" in probe[1] and "'csweep'" in probe[1], probe[1]
    assert "heapq (shearzone-example-engine 0.1.0)" in probe[2], probe[2]
    assert "csweep (shearzone-example-c-engine 0.1.0)" in probe[2], probe[2]
    # the checkout is not on sys.path; this environment's site-packages may be (a plain path
    # for the dependencies, its .pth files not run), even where it lives inside the checkout
    outer = {Path(sysconfig.get_paths()[k]).resolve() for k in ("purelib", "platlib")}
    for entry in probe[3:]:
        if entry and Path(entry).resolve() not in outer:
            assert not Path(entry).resolve().is_relative_to(REPO), entry


@pytest.mark.parametrize("engine", list(PLUGINS.values()))
def test_the_engine_suite_passes_from_the_wheels_under_the_variable(installed, engine):
    """``SHEARZONE_TEST_ENGINE=NAME pytest --pyargs shearzone_graph.engine_suite``, from the install:
    every test of the shipped suite, on each example plugin (about 25 s for csweep, 60 s for
    heapq, the pure-Python one)."""
    py, env, work = installed
    proc = _run([py, "-m", "pytest", "--pyargs", "shearzone_graph.engine_suite", "-q",
                 "-p", "no:cacheprovider"],
                env={**env, "SHEARZONE_TEST_ENGINE": engine}, cwd=work, timeout=1800)
    last = proc.stdout.strip().splitlines()[-1]
    assert " passed" in last and "failed" not in last and "error" not in last, last
