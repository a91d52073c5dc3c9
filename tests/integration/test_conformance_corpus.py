"""The conformance corpus: written by the oracle, passed by every engine and by an external one.

The protocol of docs/conformance.md is exercised end to end: the corpus is
exported, a tiny engine in plain Python (examples/conformance/reference_engine.py)
runs as an external command on the cases, and a deliberately wrong engine (the
same, but ending on the other side of every tie) must be rejected.
"""

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from shearzone_graph import Scene, minimal_band
from shearzone_graph.conformance import (FORMAT, CorpusError, check_corpus, corpus_cases,
                                         export_corpus, read_band_output)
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
                            "scale-down", "subnormal", "integer-ties",
                            "R60-H30-", "R150-H75-"):   # the default scene's size, and R_s 150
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
    assert read_band_output("\ncost 2.5\r\n\n3 0\r\n") == (2.5, [[3, 0]])
    for text, msg in [
            ("", "no 'cost VALUE' line"),
            ("1 2\n", "line 1: expected 'cost VALUE' (a decimal or float.hex number), got '1 2'"),
            ("cost two\n", "line 1: expected 'cost VALUE'"),
            ("cost 1\n3 0\n2 x\n", "line 3: expected 'r h' (two integers), got '2 x'"),
            ("cost 1\n3 0\n2 1.0\n", "line 3: expected 'r h' (two integers), got '2 1.0'"),
            ("cost 1\n3 0 1\n", "line 2: expected 'r h'"),
            ("cost 1\n\u0663 0\n", "line 2: expected 'r h'"),     # int() would read it
            ("cost 1\n3 0\ncost 2\n", "line 3: expected 'r h' (two integers), got a second "
                                      "'cost' line")]:
        with pytest.raises(ValueError) as err:
            read_band_output(text)
        assert msg in str(err.value), (text, str(err.value))
    with pytest.raises(ValueError) as err:     # a long line is cut in the message
        read_band_output("cost 1\n" + "7" * 100_000 + "\n")
    assert "line 2" in str(err.value) and "(100000 characters)" in str(err.value)
    assert len(str(err.value)) < 200


def test_full_corpus_reaches_large_lattices():
    names = [n for n, _, _ in corpus_cases(quick=False)]
    assert any("R600" in n for n in names) and any("R300" in n for n in names)
    page = (ROOT / "docs" / "conformance.md").read_text()
    quick = sum(1 for _ in corpus_cases(quick=True))
    assert f"The quick corpus has {quick} cases" in page and f"the full one {len(names)}." in page


def test_the_page_names_every_field_of_the_corpus_files(corpus):
    folder, names = corpus
    page = (ROOT / "docs" / "conformance.md").read_text()
    case = folder / names[0]
    keys = set(json.loads((folder / "corpus.json").read_text()))
    for f in ("scene.json", "expected.json"):
        keys |= set(json.loads((case / f).read_text()))
    keys |= set(json.loads((case / "scene.json").read_text())["scene"])
    assert "r_max" in keys
    for key in sorted(keys):
        assert f"`{key}`" in page, key
    for word in ("shlex.split", "not by a shell", "UTF-8", "exits with\nstatus 0",
                 "process group", "warning line"):
        assert word.replace("\n", " ") in " ".join(page.split()), word


@pytest.mark.slow
def test_whole_quick_corpus_through_the_protocol(corpus, full):
    """docs/conformance.md's counts: the reference engine passes every quick case and the
    wrong-side engine fails the number of cases the page says (the whole corpus: --full)."""
    if not full:
        pytest.skip("the whole corpus through the protocol takes about 40 s; the default run "
                    "sends every fourth case and every tie and zero case through it "
                    "(test_external_engines_through_the_protocol); pytest --full runs them all")
    folder, names = corpus
    good = check_corpus(folder, f"{sys.executable} {ENGINE}")
    bad = check_corpus(folder, f"{sys.executable} {ENGINE} --other-side")
    n_bad = sum(not r.ok for r in bad)
    assert all(r.ok and r.exact_cost for r in good)
    page = (ROOT / "docs" / "conformance.md").read_text()
    assert f"rejects it on {n_bad} of the {len(names)} quick cases" in page


# --- a damaged corpus, a misbehaving engine -----------------------------------------------------
FAKE = r'''
"""A fake engine: argv MODE TARGET CASE_DIR; the expected band, or MODE on the case TARGET."""
import json, os, resource, subprocess, sys, time

mode, target, case = sys.argv[1], sys.argv[2], sys.argv[-1]
name = os.path.basename(case)
if os.environ.get("FAKE_LOG"):
    with open(os.environ["FAKE_LOG"], "a") as f:
        f.write(name + "\n")
exp = json.load(open(os.path.join(case, "expected.json")))


def band(cost=exp["cost_hex"]):
    print("cost", cost)
    for r, h in exp["sites"]:
        print(r, h)


if target not in ("*", name):
    band()
elif mode == "not-utf8":
    sys.stdout.buffer.write(b"cost 1\n\xff\xfe 0\n")
elif mode == "hang":     # a child that outlives its parent, and a parent that never answers
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    with open(os.environ["FAKE_PIDS"], "a") as f:
        f.write(f"{os.getpid()} {child.pid}\n")
    time.sleep(30)
elif mode == "abort":
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    sys.stderr.write("engine: lost in the lattice\n")
    sys.stderr.flush()
    os.abort()
elif mode == "huge":
    sys.stdout.write("cost 1\n" + "7" * 50_000_000 + "\n")
elif mode == "long-line":
    print("cost 1")
    print("x" * 3000)
elif mode == "bad-site":
    print("cost", exp["cost_hex"])
    print(*exp["sites"][0])
    print("2 x")
elif mode == "off-cost":
    band(repr(float.fromhex(exp["cost_hex"]) * (1 + 1e-9)))
elif mode == "exit":
    sys.exit("first\nsecond\nboom")
elif mode == "escapes":
    sys.stderr.write("\x1b[31mred\x1b[0m\r\n")
    sys.exit(2)
elif mode == "watch":    # the checker has printed the case before this one by now
    cases = json.load(open(os.path.join(case, "..", "corpus.json")))["cases"]
    i = cases.index(name)
    shown = open(os.environ["FAKE_STDOUT"]).read()
    if i and f"pass  {cases[i - 1]}" not in shown:
        sys.exit(f"case {cases[i - 1]} not reported yet: {shown!r}")
    band()
else:
    band()
'''


@pytest.fixture(scope="module")
def fake(tmp_path_factory):
    path = tmp_path_factory.mktemp("engine") / "fake_engine.py"
    path.write_text(FAKE)
    return lambda mode="good", target="*": f"{sys.executable} {path} {mode} {target}"


@pytest.fixture
def small(corpus, tmp_path):
    """Three tiny cases, copied (not linked), to be damaged."""
    folder, names = corpus
    picked = [names[0], names[1], "free-midpoint-8-H1"]
    d = tmp_path / "small"
    d.mkdir()
    for name in picked:
        shutil.copytree(folder / name, d / name)
    index = json.loads((folder / "corpus.json").read_text())
    (d / "corpus.json").write_text(json.dumps({**index, "cases": picked}))
    return d, picked


def _edit_json(path, fn):
    d = json.loads(path.read_text())
    fn(d)
    path.write_text(json.dumps(d))


def _edit_lines(path, fn):
    lines = path.read_text().split("\n")
    fn(lines)
    path.write_text("\n".join(lines))


def _set(**kw):
    return lambda d: d.update(kw)


def _scene(**kw):
    return lambda d: d["scene"].update(kw)


def _double_cost(d):
    c = 2 * float.fromhex(d["cost_hex"])
    d.update(cost=f"{c:.17g}", cost_hex=c.hex())


def _replace_value(lines):
    row = lines[2].split()
    row[0] = "1.5"
    lines[2] = " ".join(row)


def _link_to_device(p):
    p.unlink()
    p.symlink_to("/dev/zero")


# damage done to the corpus (folder d, the last case c) -> the file blamed, words of the message
DAMAGES = {
    "case folder missing": (lambda d, c: shutil.rmtree(d / c), "", ["listed in corpus.json",
                                                                     "missing"]),
    "corpus.json an array": (lambda d, c: (d / "corpus.json").write_text("[]"), "corpus.json",
                             ["a JSON object", "array"]),
    "corpus.json not JSON": (lambda d, c: (d / "corpus.json").write_text("{"), "corpus.json",
                             ["not JSON"]),
    "corpus.json without cases": (lambda d, c: _edit_json(d / "corpus.json",
                                                          lambda j: j.pop("cases")),
                                  "corpus.json", ["'cases' is missing"]),
    "corpus.json cases not names": (lambda d, c: _edit_json(d / "corpus.json",
                                                            _set(cases=[1])),
                                    "corpus.json", ["'cases'[0] = 1", "not a case folder"]),
    "corpus.json case outside": (lambda d, c: _edit_json(d / "corpus.json",
                                                         _set(cases=["../x"])),
                                 "corpus.json", ["'../x'", "not a case folder"]),
    "corpus.json case of two lines": (lambda d, c: _edit_json(d / "corpus.json",
                                                              _set(cases=["a\nb"])),
                                      "corpus.json", ["'a\\nb'", "not a case folder"]),
    "corpus.json case twice": (lambda d, c: _edit_json(d / "corpus.json",
                                                       _set(cases=[c, c])),
                               "corpus.json", ["listed twice"]),
    "corpus.json other format": (lambda d, c: _edit_json(d / "corpus.json",
                                                         _set(format=FORMAT + 1)),
                                 "corpus.json", [f"format {FORMAT + 1}",
                                                 f"reads format {FORMAT}"]),
    "corpus.json of format 1": (lambda d, c: _edit_json(d / "corpus.json", _set(format=1)),
                                "corpus.json", ["format 1", f"reads format {FORMAT}"]),
    "corpus.json without checksums": (lambda d, c: _edit_json(d / "corpus.json",
                                                              lambda j: j.pop("files")),
                                      "corpus.json", ["'files' is missing"]),
    "corpus.json checksum not hex": (lambda d, c: _edit_json(
        d / "corpus.json", lambda j: j["files"].__setitem__(f"{c}/scene.json", "x")),
        "corpus.json", ["must be a SHA-256"]),
    "corpus.json without a case file's checksum": (lambda d, c: _edit_json(
        d / "corpus.json", lambda j: j["files"].pop(f"{c}/strength.txt")),
        "strength.txt", ["not listed in corpus.json's 'files'"]),
    # edits that leave the files consistent with each other: only the checksum finds them
    "scene.json disorder edited": (lambda d, c: _edit_json(d / c / "scene.json",
                                                           _scene(disorder=0.9)),
                                   "scene.json", ["SHA-256", "changed after the export"]),
    "scene.json refresh edited": (lambda d, c: _edit_json(d / c / "scene.json",
                                                          _scene(refresh="nnn")),
                                  "scene.json", ["SHA-256", "changed after the export"]),
    "scene.json reformatted": (lambda d, c: _edit_json(d / c / "scene.json", lambda j: None),
                               "scene.json", ["SHA-256", "changed after the export"]),
    "strength.txt rewritten in another notation": (
        lambda d, c: _edit_lines(d / c / "strength.txt",
                                 lambda ln: ln.__setitem__(1, ln[1] + "  ")),
        "strength.txt", ["SHA-256", "changed after the export"]),
    "expected.json without cost": (lambda d, c: _edit_json(d / c / "expected.json",
                                                           lambda j: j.pop("cost")),
                                   "expected.json", ["'cost' is missing"]),
    "expected.json cost not a number": (lambda d, c: _edit_json(d / c / "expected.json",
                                                                _set(cost="cheap")),
                                        "expected.json", ["'cost' must be a decimal number",
                                                          "'cheap'"]),
    "expected.json cost and cost_hex differ": (lambda d, c: _edit_json(d / c / "expected.json",
                                                                       _set(cost="1.5")),
                                               "expected.json", ["'cost' 1.5 and 'cost_hex'"]),
    "expected.json site not a pair": (lambda d, c: _edit_json(
        d / c / "expected.json", lambda j: j["sites"].__setitem__(1, [1, "a"])),
        "expected.json", ["'sites'[1] must be an [r, h] pair", "[1, 'a']"]),
    "expected.json site off the lattice": (lambda d, c: _edit_json(
        d / c / "expected.json", lambda j: j["sites"].__setitem__(1, [1, 99])),
        "expected.json", ["'sites'[1] = [1, 99] lies off the lattice"]),
    "expected.json band not of this field": (lambda d, c: _edit_json(d / c / "expected.json",
                                                                     _double_cost),
                                             "expected.json", ["not the cost of 'sites'"]),
    "expected.json other format": (lambda d, c: _edit_json(d / c / "expected.json",
                                                           _set(format=FORMAT + 1)),
                                   "expected.json", [f"format {FORMAT + 1}"]),
    "expected.json a device": (lambda d, c: _link_to_device(d / c / "expected.json"),
                               "expected.json", ["not a regular file"]),
    "scene.json without a field": (lambda d, c: _edit_json(d / c / "scene.json",
                                                           lambda j: j["scene"].pop("stencil")),
                                   "scene.json", ["'scene' lacks 'stencil'"]),
    "scene.json bad value": (lambda d, c: _edit_json(d / c / "scene.json", _scene(stencil=7)),
                             "scene.json", ["stencil must be 8 or 16, got 7"]),
    "scene.json r_max": (lambda d, c: _edit_json(d / c / "scene.json", _scene(r_max=99)),
                         "scene.json", ["'r_max' is 99", "r_max 12"]),
    "scene.json other format": (lambda d, c: _edit_json(d / c / "scene.json", _set(format="1")),
                                "scene.json", ["format '1'"]),
    "strength.txt edited": (lambda d, c: _edit_lines(d / c / "strength.txt", _replace_value),
                            "strength.txt", ["line 3, value 1 (r = 1, h = 0): '1.5'",
                                             "strength.npy holds"]),
    "strength.txt header": (lambda d, c: _edit_lines(d / c / "strength.txt",
                                                     lambda ln: ln.__setitem__(0, "9 9")),
                            "strength.txt", ["line 1: expected 'n_r n_h' = '13 2'", "'9 9'"]),
    "strength.txt short": (lambda d, c: _edit_lines(d / c / "strength.txt",
                                                    lambda ln: ln.__delitem__(slice(-3, None))),
                           "strength.txt", ["expected 13 lines of values", "got 11"]),
    "strength.npy missing": (lambda d, c: (d / c / "strength.npy").unlink(), "strength.npy",
                             ["missing"]),
    "strength.npy other shape": (lambda d, c: np.save(d / c / "strength.npy", np.zeros((2, 2))),
                                 "strength.npy", ["shape (2, 2)", "(13, 2)"]),
    "strength.npy not an array": (lambda d, c: (d / c / "strength.npy").write_text("hello"),
                                  "strength.npy", ["not a .npy array"]),
}


@pytest.mark.parametrize("damage", list(DAMAGES))
def test_a_damaged_corpus_is_named_and_nothing_runs(small, fake, tmp_path, damage, capsys,
                                                    monkeypatch):
    from shearzone_graph.cli import main

    folder, names = small
    fn, file, words = DAMAGES[damage]
    fn(folder, names[-1])
    on_case = file not in ("corpus.json",)
    blamed = folder / names[-1] / file if on_case else folder / file
    blamed = str(blamed).rstrip("/")
    log = tmp_path / "ran.txt"
    monkeypatch.setenv("FAKE_LOG", str(log))
    with pytest.raises(CorpusError) as err:
        check_corpus(folder, fake())
    assert err.value.file == blamed and err.value.case == (names[-1] if on_case else None)
    for w in words:
        assert w in err.value.message, (w, err.value.message)
    rc = main(["conformance", "check", str(folder), "--command", fake()])
    out, msg = capsys.readouterr()
    assert rc == 2 and out == "" and msg.count("\n") == 1 and "Traceback" not in msg, msg
    assert msg.startswith("shearzone conformance: error: FOLDER: " + blamed)
    assert (f"(case {names[-1]!r})" in msg) == on_case
    assert not log.exists()          # checked before any engine runs


def test_a_corpus_of_another_version_warns(small, fake, capsys):
    from shearzone_graph.cli import main

    folder, names = small
    _edit_json(folder / "corpus.json", _set(version="0.0.1"))
    assert main(["conformance", "check", str(folder), "--command", fake()]) == 0
    out, err = capsys.readouterr()
    assert err.count("\n") == 1 and "corpus.json: written by version 0.0.1" in err, err
    assert out.splitlines()[-1].startswith("3 of 3 cases pass")
    assert main(["conformance", "check", str(folder), "--command", fake(), "-q"]) == 0
    assert capsys.readouterr() == ("", "")


def _gone(pid, wait=10.0):
    """Has ``pid`` ended (or is it a zombie waiting to be reaped by init)?"""
    import time

    end = time.monotonic() + wait
    while time.monotonic() < end:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return True
        try:
            if Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z":
                return True
        except (OSError, IndexError):
            pass
        time.sleep(0.02)
    return False


# engine misbehaviour on the first case -> words of its FAIL message (the other cases pass)
ENGINES = {
    "not-utf8": ["output is not UTF-8 (byte 0xff at offset 7)"],
    "abort": ["engine killed by SIGABRT (status -6): engine: lost in the lattice"],
    "exit": ["engine exited 1: first | second | boom"],
    "escapes": ["engine exited 2: \\x1b[31mred\\x1b[0m"],
    "huge": ["more than", "bytes on stdout", "the engine was stopped"],
    "long-line": ["unreadable output: line 2: expected 'r h' (two integers), got 'xxx",
                  "(3000 characters)"],
    "bad-site": ["unreadable output: line 3: expected 'r h' (two integers), got '2 x'"],
    "off-cost": ["expected", "relative difference 1.0e-09, more than 1e-12"],
}


@pytest.mark.parametrize("mode", list(ENGINES))
def test_a_misbehaving_engine_fails_its_case_and_the_check_goes_on(small, fake, mode):
    folder, names = small
    res = check_corpus(folder, fake(mode, names[0]), timeout=60)
    assert [r.ok for r in res] == [False, True, True], res
    msg = res[0].message
    for w in ENGINES[mode]:
        assert w in msg, (w, msg)
    assert len(msg) < 300 and "\n" not in msg


def test_a_hanging_engine_is_killed_with_its_children(small, fake, tmp_path, monkeypatch,
                                                      capsys):
    from shearzone_graph.cli import main

    folder, names = small
    pids = tmp_path / "pids.txt"
    monkeypatch.setenv("FAKE_PIDS", str(pids))
    try:
        rc = main(["conformance", "check", str(folder), "--command", fake("hang", names[1]),
                   "--timeout", "1.5"])
        out = capsys.readouterr().out.splitlines()
        assert rc == 1
        assert out[1] == (f"FAIL  {names[1]}  no answer within 1.5 s: the engine and every "
                          "process in its group were killed")
        assert out[0].startswith("pass") and out[2].startswith("pass")
        engine, child = map(int, pids.read_text().split())
        assert _gone(engine) and _gone(child)
    finally:
        for pid in map(int, pids.read_text().split() if pids.exists() else []):
            try:
                os.kill(pid, 9)
            except ProcessLookupError:
                pass


def test_each_case_is_reported_as_it_is_done_and_q_is_quiet(small, fake, tmp_path):
    folder, names = small
    shown = tmp_path / "stdout.txt"
    cmd = [sys.executable, "-m", "shearzone_graph.cli", "conformance", "check", str(folder),
           "--command", fake("watch")]
    env = {**os.environ, "FAKE_STDOUT": str(shown), "PYTHONPATH": str(ROOT)}
    with open(shown, "w") as f:
        proc = subprocess.run(cmd, stdout=f, stderr=subprocess.PIPE, text=True, env=env,
                              timeout=120)
    assert proc.returncode == 0, (proc.stderr, shown.read_text())
    assert shown.read_text().splitlines() == [f"pass  {n}" for n in names] + [
        "3 of 3 cases pass (3 with the cost bit for bit)"]
    # -q: nothing for passing cases, only the FAIL lines; no summary
    proc = subprocess.run(cmd + ["-q"], capture_output=True, text=True, env=env, timeout=120)
    assert (proc.returncode, proc.stdout, proc.stderr) == (0, "", "")
    proc = subprocess.run(cmd[:-1] + [fake("bad-site", names[1]), "-q"], capture_output=True,
                          text=True, env=env, timeout=120)
    assert proc.returncode == 1 and proc.stderr == ""
    assert proc.stdout.splitlines() == [f"FAIL  {names[1]}  unreadable output: line 3: "
                                        "expected 'r h' (two integers), got '2 x'"]


# --- an installed engine: one worker process for all cases --------------------------------------
MISBEHAVING = r'''
import os, signal, sys, time
from shearzone_graph.engines.scipy_engine import ScipyEngine


class Moody(ScipyEngine):
    """The oracle, except on the lattices chosen by their split radius."""
    name = "moody"
    speed_rank = {}
    paths = ("free",)                      # directed cases: not served (skipped)

    def compute(self, graph):
        R = graph.scene.split_radius
        print("chatter on stdout that must not reach the answer")
        os.write(1, b"and some from fd 1\n")
        if R == 3:
            raise ArithmeticError("no luck at R_s = 3")
        if R == 12 and graph.scene.cost_rule == "arrival":
            time.sleep(60)
        if R == 30 and graph.scene.cost_rule == "arrival" and graph.scene.stencil == 16:
            os.kill(os.getpid(), signal.SIGSEGV)
        return super().compute(graph)
'''


@pytest.fixture
def moody(tmp_path, monkeypatch):
    from shearzone_graph.engines import registry

    site = tmp_path / "site"
    site.mkdir()
    (site / "moody_engine.py").write_text(MISBEHAVING)
    info = site / "moody_engine-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: moody-engine\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text("[shearzone_graph.engines]\nmoody = moody_engine:Moody\n")
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    registry.reload_plugins()
    yield "moody"
    monkeypatch.undo()
    registry.reload_plugins()


def _count_starts(monkeypatch) -> list:
    from shearzone_graph import _conformance_worker as w

    starts = []
    real = w.subprocess.Popen

    def popen(argv, *a, **kw):
        starts.append(argv)
        return real(argv, *a, **kw)

    monkeypatch.setattr(w.subprocess, "Popen", popen)
    return starts


def test_an_installed_engine_answers_every_case_from_one_worker(corpus, monkeypatch):
    folder, names = corpus
    starts = _count_starts(monkeypatch)
    res = check_corpus(folder, engine="scipy", timeout=120)
    assert len(res) == len(names) and all(r.ok and r.exact_cost for r in res), \
        [(r.name, r.message) for r in res if not r.ok][:3]
    assert len(starts) == 1                                  # not one Python per case
    assert any("R150" in r.name for r in res)


def test_an_installed_engine_that_raises_hangs_or_crashes_fails_those_cases_alone(
        corpus, moody, monkeypatch, capsys):
    from shearzone_graph.cli import main

    folder, names = corpus
    raise_, hang, crash = ("free-midpoint-8-R3-H2-a0", "free-arrival-8-R12-H8-a0.5",
                           "free-arrival-16-R30-H15-a1")
    picked = [raise_, hang, "free-midpoint-8-R12-H8-a0", crash, "free-midpoint-16-R60-H30-a0.5",
              "directed-midpoint-8-R12-H8-a0"]
    assert set(picked) <= set(names)
    starts = _count_starts(monkeypatch)
    rc = main(["conformance", "check", str(_subset(folder, picked)), "--engine", "moody",
               "--timeout", "6"])
    out = capsys.readouterr().out.splitlines()
    assert rc == 1
    assert out[0].startswith(f"FAIL  {raise_}  engine raised ArithmeticError: no luck at R_s = 3")
    assert out[1] == (f"FAIL  {hang}  no answer within 6 s: the engine worker and every "
                      "process in its group were killed")
    assert out[2] == f"pass  {picked[2]}"                    # the chatter went to stderr
    assert out[3].startswith(f"FAIL  {crash}  engine worker killed by SIGSEGV during the case")
    assert out[4] == f"pass  {picked[4]}"
    assert out[5].startswith(f"skip  {picked[5]}  not served: engine 'moody' cannot serve")
    assert out[6] == "2 of 5 cases pass (2 with the cost bit for bit); 1 skipped: variants the " \
                     "engine does not serve"
    assert len(starts) == 3                # the first worker, and one after each killed one
    assert main(["conformance", "check", str(folder), "--engine", "nope"]) == 2
    assert "--engine: engine must be one of" in capsys.readouterr().err


def test_the_example_plugin_passes_the_corpus_through_check_engine(corpus, tmp_path,
                                                                    monkeypatch, capsys):
    """examples/engine_plugin, visible as an installed distribution, passes every quick case
    (the default scene's lattice and R_s = 150 among them), costs bit for bit."""
    from shearzone_graph.cli import main
    from shearzone_graph.engines import registry

    folder, names = corpus
    plugin = ROOT / "examples" / "engine_plugin"
    info = tmp_path / "site" / "shearzone_example_engine-0.1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: shearzone-example-engine\n"
                                   "Version: 0.1.0\n")
    (info / "entry_points.txt").write_text("[shearzone_graph.engines]\n"
                                           "heapq = shearzone_example_engine:HeapqEngine\n")
    monkeypatch.syspath_prepend(str(plugin / "src"))
    monkeypatch.syspath_prepend(str(tmp_path / "site"))
    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    registry.reload_plugins()
    try:
        assert main(["conformance", "check", str(folder), "--engine", "heapq", "-q"]) == 0
        assert capsys.readouterr().out == ""
    finally:
        monkeypatch.undo()
        registry.reload_plugins()
