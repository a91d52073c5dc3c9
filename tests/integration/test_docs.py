"""The docs are generated from code: check that the generators run and the examples hold.

* the teaching walk-through, a notebook kept as jupytext's percent format
  (docs/teaching/walkthrough.py), runs in a Jupyter kernel of this interpreter
  without an error, writes non-empty PNGs (into a temporary folder), and the
  committed docs/teaching.md is the page written from it (its time is a
  benchmark's business, not a test's: a budget here fails on a loaded machine
  and passes a regression on a fast one);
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
from contextlib import redirect_stdout
from pathlib import Path

import numpy as np
import pytest

from shearzone_graph.reproducibility import printout_difference

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"

PNGS = ["01_graph.png", "02_band.png", "03_refresh.png", "04_next_band.png", "05_ensemble.png",
        "06_zones.png"]


def _run(*args, timeout=120):
    return subprocess.run([sys.executable, *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout,
                          env={**__import__("os").environ, "PYTHONPATH": str(ROOT),
                               "MPLBACKEND": "Agg"})


def _load_generator():
    spec = importlib.util.spec_from_file_location("make_walkthrough",
                                                  DOCS / "teaching" / "make_walkthrough.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script


def test_walkthrough_kernel_is_this_interpreter():
    # not whatever "python3" kernelspec the machine has: the kernel is ipykernel on the
    # interpreter (and so the environment) running the tests
    km = _load_generator()._kernel_manager_class()()
    assert km.kernel_spec.argv[:3] == [sys.executable, "-m", "ipykernel_launcher"]


def test_walkthrough_notebook(tmp_path, capsys):
    # the notebook docs/teaching/walkthrough.py, converted by jupytext and run by nbclient in a
    # kernel of this interpreter (the package's DeprecationWarnings are errors there: the page
    # teaches the public API); the generator writes the PNGs, the page and the executed notebook
    import nbformat

    script = _load_generator()
    executed = tmp_path / "walkthrough.ipynb"
    assert script.main(["--out", str(tmp_path), "--ipynb", str(executed)]) == 0
    assert capsys.readouterr().out.startswith(f"wrote 6 PNGs to {tmp_path.resolve()}")
    nb = nbformat.read(executed, as_version=4)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.execution_count for c in code), "a code cell did not run"
    errors = [o for c in code for o in c.outputs if o.output_type == "error"]
    assert not errors, errors
    for name in PNGS:
        p = tmp_path / name
        assert p.exists(), f"{name} not written"
        assert p.stat().st_size > 1000, f"{name} is (nearly) empty"
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", f"{name} is not a PNG"
    assert script.pictures(nb) == PNGS, "the notebook does not show the pictures it saves"
    page = (tmp_path / "teaching.md").read_text()
    for name in PNGS:
        assert f"]({name})" in page, f"the page does not show {name}"
    # the committed page is the one written from the notebook (same seed, same numbers)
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
MODULES = ["scene", "rules", "strength", "graph", "engines.registry", "testing", "fits", "analysis", "stats",
           "dynamics", "config", "store", "sweep", "observables", "continuum.rays",
           "continuum.discretised", "continuum.asymptotes", "cli", "cli.kit", "reproducibility"]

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


# --- statements that the band rule made false ------------------------------------------------
#: Phrases saying that engines break ties on their own, or give other trajectories: the model
#: defines one band per field, and every engine returns it (docs/model.md).
STALE = [r"engines?\s+(?:that\s+)?breaks?\s+(?:exact\s+)?ties\s+differently",
         r"break\s+them\s+differently", r"same\s+ensemble,\s+not\s+the\s+same\s+trajectory",
         r"compared\s+by\s+cost,\s+never\s+by\s+node\s+lists",
         r"different\s+\(equally\s+valid\)\s+realisations"]


def test_no_page_says_engines_break_ties_differently():
    assert re.search(STALE[0], "engines that break exact ties differently give", re.I)
    texts = [ROOT / "README.md", *DOCS.glob("*.md"), *DOCS.glob("teaching/*.py"),
             *(ROOT / "shearzone_graph").rglob("*.py"), *(ROOT / "benchmarks").glob("*.py"),
             *(ROOT / "validation").glob("*.py"), *(ROOT / "validation").glob("*.md")]
    found = [f"{p.relative_to(ROOT)}: {m.group(0)!r}" for p in texts
             for pat in STALE for m in re.finditer(pat, p.read_text(), re.I | re.S)]
    assert found == []


def test_no_tracked_symlink_points_outside_the_repository():
    """A tracked link to a folder outside the checkout (it was `.venv-main`) dangles in every
    other clone."""
    proc = subprocess.run(["git", "ls-files", "-s"], cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip("not a git checkout: no tracked files to look at")
    links = [line.split("\t", 1)[1] for line in proc.stdout.splitlines() if line.startswith("120000")]
    outside = [p for p in links if not (ROOT / p).resolve().is_relative_to(ROOT.resolve())]
    assert outside == [], f"tracked symlinks that leave the repository: {outside}"
