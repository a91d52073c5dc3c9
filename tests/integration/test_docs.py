"""The docs are generated from code: check that the generators run and the examples hold.

* the teaching walk-through script runs (into a temporary folder) and writes
  non-empty PNGs and its page (its time is a benchmark's business, not a test's:
  a budget here fails on a loaded machine and passes a regression on a fast one);
* docs/api.md is what docs/make_api.py generates from the current docstrings;
* the runnable examples pasted into docs/reproducibility.md and
  docs/conformance.md still print the output pasted below them (exactly, but for
  full-precision numbers, which agree to the cross-CPU contract of that page);
* the doctests of the public modules pass (as ``python -m doctest`` would run
  them, one test per docstring).
"""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import io
import re
import subprocess
import sys
import warnings
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from shearzone_graph.reproducibility import printout_difference

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"

PNGS = ["01_graph.png", "02_band.png", "03_refresh.png", "04_next_band.png", "05_ensemble.png"]


def _run(*args, timeout=120):
    return subprocess.run([sys.executable, *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout,
                          env={**__import__("os").environ, "PYTHONPATH": str(ROOT),
                               "MPLBACKEND": "Agg"})


def test_walkthrough_script(tmp_path, capsys):
    # in this process: the script's imports are this suite's, and the figures are its work
    spec = importlib.util.spec_from_file_location("make_walkthrough",
                                                  DOCS / "teaching" / "make_walkthrough.py")
    script = importlib.util.module_from_spec(spec)
    with warnings.catch_warnings():
        # the page teaches the public API: nothing the package calls deprecated
        warnings.filterwarnings("error", message="shearzone_graph", category=DeprecationWarning)
        spec.loader.exec_module(script)
        assert script.main(["--out", str(tmp_path)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote 5 PNGs to {tmp_path}")
    for name in PNGS:
        p = tmp_path / name
        assert p.exists(), f"{name} not written"
        assert p.stat().st_size > 1000, f"{name} is (nearly) empty"
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{name} is not a PNG"
    page = (tmp_path / "teaching.md").read_text()
    for name in PNGS:
        assert f"]({name})" in page, f"the page does not show {name}"
    # the committed page is the one the script writes (same seed, same numbers)
    committed = (DOCS / "teaching.md").read_text()
    strip = lambda t: re.sub(r"\]\((?:teaching/)?([0-9a-z_]+\.png)\)", r"](\1)", t)  # noqa: E731
    why = printout_difference(strip(page), strip(committed))
    assert why is None, \
        f"docs/teaching.md is stale ({why}): run `python docs/teaching/make_walkthrough.py`"


def test_api_page_in_sync():
    proc = _run(DOCS / "make_api.py", "--check")
    assert proc.returncode == 0, proc.stderr + proc.stdout


# --- examples pasted into the docs -----------------------------------------------------
def _examples(page: Path):
    """``(code, expected output)`` of each ```python block followed by a ```text block."""
    text = page.read_text()
    pat = re.compile(r"```python\n(.*?)```\s*\n(?:[^\n`]*\n)*?```text\n(.*?)```", re.S)
    return [(m.group(1), m.group(2)) for m in pat.finditer(text)]


@pytest.mark.parametrize("page", ["reproducibility.md", "conformance.md"])
def test_doc_examples_print_what_is_pasted(page, tmp_path, monkeypatch):
    path = DOCS / page
    examples = _examples(path)
    assert examples, f"docs/{page} has no ```python / ```text example pair"
    monkeypatch.chdir(tmp_path)   # examples may write checkpoints into the working folder
    # examples may register engines: keep them out of the registry other tests see
    from shearzone_graph.engines import registry
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    namespace = {"__name__": "__docs__"}   # the blocks of a page run in one session, in order
    for code, want in examples:
        buf = io.StringIO()
        with redirect_stdout(buf):
            exec(compile(code, f"docs/{page}", "exec"), namespace)
        why = printout_difference(buf.getvalue(), want)
        assert why is None, f"docs/{page}: example output changed ({why}):\n{buf.getvalue()}"


# --- doctests ------------------------------------------------------------------------------
MODULES = ["scene", "rules", "strength", "graph", "engines.registry", "testing", "fits", "stats",
           "dynamics", "config", "store", "sweep", "observables", "continuum.rays",
           "continuum.discretised", "continuum.asymptotes", "cli", "reproducibility"]

# Docstring examples that are wrong in the package (reported, not edited here).


def _doctests():
    finder = doctest.DocTestFinder(exclude_empty=True)
    out = []
    for m in MODULES:
        mod = importlib.import_module(f"shearzone_graph.{m}")
        for t in finder.find(mod):
            if t.examples and t.name.startswith(mod.__name__):
                out.append(pytest.param(t, id=t.name))
    return out


@pytest.mark.parametrize("test", _doctests())
def test_doctest(test):
    runner = doctest.DocTestRunner(verbose=False)
    buf = io.StringIO()
    state = np.get_printoptions()
    try:
        runner.run(test, out=buf.write)
    finally:
        np.set_printoptions(**state)
    res = runner.summarize(verbose=False)
    assert res.failed == 0, buf.getvalue()
