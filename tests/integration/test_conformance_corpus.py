"""The conformance corpus: written by the oracle, passed by every engine and by an external one.

The protocol of docs/conformance.md is exercised end to end: the corpus is
exported, a tiny engine in plain Python (examples/conformance/reference_engine.py)
runs as an external command on the cases, and a deliberately wrong engine (the
same, but ending on the other side of every tie) must be rejected.
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from shearzone_graph import Scene, minimal_band
from shearzone_graph.conformance import (FORMAT, check_corpus, corpus_cases, export_corpus,
                                         read_band_output)
from shearzone_graph.engines import engines_for

ROOT = Path(__file__).resolve().parents[2]
ENGINE = ROOT / "examples" / "conformance" / "reference_engine.py"


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    d = tmp_path_factory.mktemp("corpus")
    n = export_corpus(d, quick=True, progress=False)
    index = json.loads((d / "corpus.json").read_text())
    assert n == len(index["cases"]) and index["format"] == FORMAT and index["version"]
    return d, index["cases"]


def _subset(folder, names):
    """The same corpus with only ``names`` listed (keeps the external runs short)."""
    index = json.loads((folder / "corpus.json").read_text())
    index["cases"] = names
    sub = folder / "subset"
    sub.mkdir(exist_ok=True)
    for name in names:
        link = sub / name
        if not link.exists():
            link.symlink_to(folder / name)
    (sub / "corpus.json").write_text(json.dumps(index))
    return sub


def test_corpus_covers_every_variant_and_the_extremes(corpus):
    folder, names = corpus
    for p in ("free", "directed"):
        for c in ("midpoint", "arrival"):
            for s in (8, 16):
                v = f"{p}-{c}-{s}"
                for tag in ("a0-", "a1-", "H1", "zeros", "equal", "zero-row", "scale-up",
                            "scale-down", "subnormal", "integer-ties"):
                    assert any(n.startswith(v) and tag.rstrip("-") in n for n in names), (v, tag)
    case = folder / names[0]
    for f in ("scene.json", "strength.npy", "strength.txt", "expected.json"):
        assert (case / f).exists()
    exp = json.loads((case / "expected.json").read_text())
    assert exp["format"] == FORMAT and float.fromhex(exp["cost_hex"]) == float(exp["cost"])
    u_npy = np.load(case / "strength.npy")
    rows = (case / "strength.txt").read_text().split("\n")
    u_txt = np.array([[float(x) for x in r.split()] for r in rows[1:u_npy.shape[0] + 1]])
    np.testing.assert_array_equal(u_npy, u_txt)      # the text form round-trips exactly


def test_every_engine_passes_the_corpus(corpus):
    folder, names = corpus
    for name in names:
        sc = Scene.from_dict(json.loads((folder / name / "scene.json").read_text())["scene"])
        u = np.load(folder / name / "strength.npy")
        exp = json.loads((folder / name / "expected.json").read_text())
        for e in engines_for(sc):
            b = minimal_band(sc, u, e)
            assert b.sites.tolist() == exp["sites"], (name, e)
            assert b.cost == float.fromhex(exp["cost_hex"]), (name, e)
            assert [list(t) for t in b.tied_ends] == exp["tied_ends"], (name, e)


def test_external_engines_through_the_protocol(corpus):
    folder, names = corpus
    ties = [n for n in names if "zeros" in n or "integer-ties" in n]
    sub = _subset(folder, sorted(set(names[::4] + ties)))
    good = check_corpus(sub, f"{sys.executable} {ENGINE}")
    assert all(r.ok for r in good), [(r.name, r.message) for r in good if not r.ok][:3]
    assert sum(r.exact_cost for r in good) == len(good)      # forward sums: bit for bit
    # an engine that takes the other side of every tie: caught on the cases with ties
    bad = check_corpus(_subset(folder, ties + names[:2]), f"{sys.executable} {ENGINE} --other-side")
    failed = [r for r in bad if not r.ok]
    assert failed and all("expected" in r.message for r in failed)
    assert any("tied ends" in r.message for r in failed)     # the tie is named


def test_check_shows_progress_only_when_asked(corpus, capsys):
    folder, names = corpus
    sub = _subset(folder, names[:3])
    quiet = check_corpus(sub, f"{sys.executable} {ENGINE}", progress=False)
    assert capsys.readouterr().err == ""
    shown = check_corpus(sub, f"{sys.executable} {ENGINE}", progress=True)
    err = capsys.readouterr().err
    assert "cases" in err and "0/3" in err      # the bar (tqdm redraws at its own pace)
    assert [r.ok for r in quiet] == [r.ok for r in shown] == [True] * 3


def test_checker_reports_broken_engines(corpus, tmp_path):
    folder, names = corpus
    sub = _subset(folder, names[:3])
    crash = tmp_path / "crash.py"
    crash.write_text("import sys; sys.exit('boom')\n")
    junk = tmp_path / "junk.py"
    junk.write_text("print('hello')\n")
    for script, msg in ((crash, "exited 1: boom"), (junk, "unreadable output")):
        res = check_corpus(sub, f"{sys.executable} {script}")
        assert all(not r.ok and msg in r.message for r in res), res
    with pytest.raises(ValueError, match="corpus.json"):
        check_corpus(tmp_path, "true")


def test_read_band_output():
    assert read_band_output("cost 0x1.8p+1\n3 0\n2 1\n") == (3.0, [[3, 0], [2, 1]])
    with pytest.raises(ValueError, match="no 'cost"):
        read_band_output("1 2\n")


def test_full_corpus_reaches_large_lattices():
    names = [n for n, _, _ in corpus_cases(quick=False)]
    assert any("R600" in n for n in names) and any("R300" in n for n in names)
    page = (ROOT / "docs" / "conformance.md").read_text()
    quick = sum(1 for _ in corpus_cases(quick=True))
    assert f"The quick corpus has {quick} cases" in page and f"the full one {len(names)}." in page


@pytest.mark.slow
def test_whole_quick_corpus_through_the_protocol(corpus, full):
    """docs/conformance.md's counts: the reference engine passes every quick case and the
    wrong-side engine fails the number of cases the page says (the whole corpus: --full)."""
    if not full:
        pytest.skip("the whole corpus through the protocol takes about 40 s; the default run "
                    "sends every fourth case and every tie and zero case through it "
                    "(test_external_engines_through_the_protocol); pytest --full runs all 136")
    folder, names = corpus
    good = check_corpus(folder, f"{sys.executable} {ENGINE}")
    bad = check_corpus(folder, f"{sys.executable} {ENGINE} --other-side")
    n_bad = sum(not r.ok for r in bad)
    assert all(r.ok and r.exact_cost for r in good)
    page = (ROOT / "docs" / "conformance.md").read_text()
    assert f"rejects it on {n_bad} of the {len(names)} quick cases" in page
