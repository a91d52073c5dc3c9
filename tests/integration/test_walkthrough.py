"""The teaching notebook as a student meets it: it runs with other parameters, and what it says holds.

The notebook (docs/teaching/walkthrough.py) holds no assertions: every sentence that states a
number or a comparison is written from computed values. These tests run it through its
``parameters`` cell, as papermill does (make_walkthrough.inject), at the edits a student makes
first (another seed, a larger R_s, weaker disorder, a deeper layer), read back its values from
one extra cell, and check that its sentences say what the values say and that its exercises'
answers are right. Each run is a few seconds: the ensembles are shortened (BANDS, PAPER_BANDS).
"""

from __future__ import annotations

import ast
import importlib.util
import json
import math
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
TEACHING = ROOT / "docs" / "teaching"

#: The student's first edits (issue: each stopped the old notebook on a bare AssertionError),
#: and the default; every run with short ensembles.
GRID = {
    "default": {},
    "seed-1": {"SEED": 1},
    "R_s-16": {"R_s": 16},
    "disorder-0.9": {"disorder": 0.9},
    "H-9": {"H": 9},
}
SHORT = {"BANDS": 300, "PAPER_BANDS": 600}

#: Appended to the run: the values the notebook's sentences and answers are made of, as JSON.
PROBE = '''
import json as _json
def _v(x):
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    return x
print("WALKTHROUGH-VALUES " + _json.dumps({
    "first_kind": b1.kind, "b1_cost": float(b1.cost), "b2_len": len(b2), "shared": len(shared),
    "share_most": bool(share_most), "engines_differ": engines_differ, "same": same,
    "first_status": first.surface.status, "last_status": last.surface.status,
    "last_m": float(last.m), "last_bands": int(last.bands),
    "zones": {k: {"H": sc.fill_height, "R_s": sc.split_radius, "m": float(r.m),
                  "axis": [_v(r.axis.position), _v(r.axis.width), r.axis.status]}
              for k, (sc, r) in zones.items()},
    "paper": {"R_c": _v(res.surface.position), "W": _v(res.surface.width), "m": float(res.m),
              "command": command},
    "answer_1": answer_1, "answer_2": bool(answer_2), "answer_3": answer_3,
    "m_at": {str(k): float(v) for k, v in m_at.items()},
}))
'''


def _generator():
    spec = importlib.util.spec_from_file_location("make_walkthrough", TEACHING / "make_walkthrough.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


make_walkthrough = _generator()


def _text(outputs, kind):
    if kind == "stdout":
        return "".join(o["text"] for o in outputs if o["output_type"] == "stream" and o["name"] == "stdout")
    return "\n".join(o["data"]["text/markdown"] for o in outputs
                     if o["output_type"] == "display_data" and "text/markdown" in o.get("data", {}))


class Run:
    """One executed notebook: its sentences (Markdown it displayed), what it printed, its values."""

    def __init__(self, nb):
        self.nb = nb
        code = [c for c in nb.cells if c.cell_type == "code"]
        self.errors = [o for c in code for o in c.outputs if o.output_type == "error"]
        self.said = "\n".join(_text(c.outputs, "markdown") for c in code)
        self.printed = "\n".join(_text(c.outputs, "stdout") for c in code)
        line = next(x for x in self.printed.splitlines() if x.startswith("WALKTHROUGH-VALUES "))
        self.v = json.loads(line.split(" ", 1)[1])
        self.pictures = make_walkthrough.pictures(nb)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    import nbformat

    nb = make_walkthrough.read_notebook()
    nb.cells.append(nbformat.v4.new_code_cell(PROBE))
    out = {}
    for name, params in GRID.items():
        folder = tmp_path_factory.mktemp(name)
        ran = make_walkthrough.execute(nb, folder, parameters={**SHORT, **params})
        out[name] = (Run(ran), folder)
    return out


def test_the_cells_hold_no_assertions():
    tree = ast.parse((TEACHING / "walkthrough.py").read_text())
    asserts = [n.lineno for n in ast.walk(tree) if isinstance(n, ast.Assert)]
    assert asserts == [], f"walkthrough.py asserts on lines {asserts}: say it from the values instead"
    assert "check_band(" not in (TEACHING / "walkthrough.py").read_text()


def test_parameters_cell_is_papermills():
    nb = make_walkthrough.read_notebook()
    cells = [c for c in nb.cells if "parameters" in c.metadata.get("tags", ())]
    assert len(cells) == 1
    names = make_walkthrough._parameter_names(cells[0].source)
    assert {"SEED", "R_s", "H", "disorder", "OUT"} <= names
    ran = make_walkthrough.inject(nb, SEED=1, H=9)
    i = ran.cells.index(next(c for c in ran.cells if "parameters" in c.metadata.get("tags", ())))
    assert ran.cells[i + 1].metadata["tags"] == ["injected-parameters"]
    assert ran.cells[i + 1].source.splitlines()[1:] == ["SEED = 1", "H = 9"]
    with pytest.raises(ValueError, match="no parameter Rs"):
        make_walkthrough.inject(nb, Rs=16)


@pytest.mark.parametrize("name", list(GRID))
def test_each_edit_runs_to_the_end(runs, name):
    run, folder = runs[name]
    assert run.errors == [], [f"{e['ename']}: {e['evalue']}" for e in run.errors]
    assert run.pictures == ["01_graph.png", "02_band.png", "03_refresh.png", "04_next_band.png",
                            "05_ensemble.png", "06_zones.png"]
    for p in run.pictures:
        assert (folder / p).stat().st_size > 1000, p


@pytest.mark.parametrize("name", list(GRID))
def test_its_sentences_say_what_its_values_say(runs, name):
    run, _ = runs[name]
    v, said = run.v, run.said
    # engines, and Simulation against the hand-made steps: always the same band
    assert v["engines_differ"] is None and v["same"] == [None, None]
    assert "The scipy engine returns the same band" in said
    assert "Simulation's first two bands are the two bands above." in said
    # "an open", "a closed": never "an closed"
    assert "an closed" not in run.printed and "a open" not in run.printed
    assert f"{'an' if v['first_kind'] == 'open' else 'a'} {v['first_kind']} band" in run.printed
    # the two bands: "most" only where they share more than half of the sites
    assert ("share most of their sites" in said) == (v["shared"] > v["b2_len"] / 2) == v["share_most"]
    assert f"({v['shared']} of {v['b2_len']})" in said or f"only {v['shared']} of {v['b2_len']}" in said
    # the ensemble: the closed share it states
    if v["last_m"] == 1:
        assert "Every band kept was open (m = 1)." in said
    else:
        assert f"{100 * (1 - v['last_m']):.0f}% of the bands kept were closed (m = {v['last_m']:.3f})" in said
    assert f"After {v['last_bands']} bands" in said
    # open and closed zones: what it calls each, and the comparison
    for key in ("shallow", "deep"):
        z = v["zones"][key]
        m = z["m"]
        word = ("open" if m == 1 else "mostly open") if m > 0.5 else ("closed" if m == 0 else "mostly closed")
        assert f"at H/R_s = {z['H'] / z['R_s']:.2f} " in said.replace("At H/R_s", "at H/R_s")
        assert f"the zone is {word}" in said or f"it is {word}" in said
    fewer = v["zones"]["deep"]["m"] < v["zones"]["shallow"]["m"]
    assert ("The deeper layer has the fewer open bands" in said) == fewer
    # the paper's scene: the law's number is the law's
    assert f"R_c/R_s = {1 - 0.6 ** 2.5:.2f} for large R_s" in said


@pytest.mark.parametrize("name", list(GRID))
def test_the_exercises_answers_are_right(runs, name):
    from shearzone_graph import Scene, simulate

    run, _ = runs[name]
    v = run.v
    params = {"SEED": 2007, "R_s": 6, "H": 4, "disorder": 0.5} | GRID[name]
    # 1: the cost by hand is the band's cost
    assert math.isclose(v["answer_1"], v["b1_cost"], rel_tol=1e-12)
    # 2: alpha = 1 has no randomness, whatever the seed
    assert v["answer_2"] is True
    assert "the two seeds give the same first band" in run.said
    # 3: the first H with m < 1/2, and every lower one has m >= 1/2
    h = v["answer_3"]
    assert h is not None, "no transition found below 3 R_s"
    m_at = {int(k): m for k, m in v["m_at"].items()}
    assert m_at[h] < 0.5 and all(m_at[d] >= 0.5 for d in range(1, h))
    assert f"first at H = {h} (H/R_s = {h / params['R_s']:.2f}" in run.said
    # the answer is the model's, not the notebook's own: recomputed here
    sc = Scene(split_radius=params["R_s"], fill_height=h, disorder=params["disorder"], margin=3)
    assert simulate(sc, bands=400, rng=params["SEED"]).m == m_at[h]
    # and it lies where a small lattice switches (the paper: ~0.735 at large R_s)
    assert 0.4 <= h / params["R_s"] <= 1.5


def test_the_printed_command_runs_the_same_scene(runs, tmp_path):
    """Section 8 prints the `shearzone run` command of its `simulate` call: running it gives
    the same R_c, W and m."""
    import shlex

    from shearzone_graph import cli

    run, _ = runs["default"]
    paper = run.v["paper"]
    argv = shlex.split(paper["command"])
    assert argv[0] == "shearzone"
    argv = [a if a != "out/paper15" else str(tmp_path / "paper15") for a in argv[1:]]
    assert cli.main(argv + ["--json", str(tmp_path / "paper.json"), "--no-figure", "-q"]) == 0
    got = json.loads((tmp_path / "paper.json").read_text())
    assert got["R_c"] == pytest.approx(paper["R_c"], rel=1e-12)
    assert got["W"] == pytest.approx(paper["W"], rel=1e-12)
    assert got["m"] == pytest.approx(paper["m"], rel=1e-12)


def test_a_rerun_writes_outside_the_tracked_files(monkeypatch, tmp_path):
    sys.path.insert(0, str(TEACHING))
    try:
        import walkthrough_figures as wf
    finally:
        sys.path.remove(str(TEACHING))
    monkeypatch.delenv(wf.REFRESH_ENV, raising=False)
    default = wf.figure_folder(None)
    assert default == ROOT / "out" / "walkthrough"
    assert "out/" in (ROOT / ".gitignore").read_text().splitlines()
    monkeypatch.setenv(wf.REFRESH_ENV, "1")
    assert wf.figure_folder(None) == TEACHING
    assert wf.figure_folder(tmp_path / "x") == tmp_path / "x" and (tmp_path / "x").is_dir()


def test_tick_labels_do_not_overlap_at_R_s_16():
    """The lattice's ticks: every site on a small one, thinned on a larger one (at R_s = 16 the
    ensemble's 20 columns had labels on top of each other)."""
    import matplotlib

    matplotlib.use("Agg")
    sys.path.insert(0, str(TEACHING))
    try:
        import walkthrough_figures as wf
    finally:
        sys.path.remove(str(TEACHING))
    from shearzone_graph import Scene, Simulation

    assert list(wf._ticks(10)) == list(range(10))
    for n in range(1, 400):
        t = wf._ticks(n)
        assert 1 <= len(t) <= 11 and t[0] == 0 and t[-1] < n
    scene = Scene(split_radius=16, fill_height=9, disorder=0.5, margin=3)
    sim = Simulation(scene, rng=1)
    snaps = []
    for n in (1, 10, 40, 80):
        sim.run(n - sim.n, progress=False)
        snaps.append((n, sim.result()))
    import matplotlib.pyplot as plt

    with plt.style.context("default"):
        fig = wf.draw_ensemble.__wrapped__(scene, snaps, 1)
    fig.canvas.draw()
    for ax in fig.axes:
        boxes = [t.get_window_extent() for t in ax.get_xticklabels() if t.get_text()]
        for a, b in zip(boxes, boxes[1:]):
            assert a.x1 < b.x0, f"overlapping tick labels on {ax.get_title()!r}"
    plt.close(fig)
