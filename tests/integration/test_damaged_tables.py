"""Damaged validation tables and history files, generated: one line, status 2, nothing changed.

Every committed table of the validation is read through ``validation.schema``. Here each is
damaged on a copy under ``tmp_path`` (bits flipped, cut at several places, a column
deleted, a cell of the wrong type or blank, random bytes, NUL bytes, empty), and each damage
must be refused in one line naming the file (and the row and field, where there is one),
by the reader and by the commands (``python -m validation.campaign``,
``python -m validation.history``) with status 2, no traceback, and the damaged file left as
it was. History sources (``COMMIT:FILE``) that are options, paths out of the repository,
or not commits are refused before git runs, and nothing is written anywhere.

A fixture checks that no test here changes a committed file.
"""

import hashlib
import json
import os
import random
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from validation import campaign, history, schema

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "docs" / "figures" / "validation"
#: The committed tables and where they live.
COMMITTED = sorted([*DATA.glob("*.csv"), *DATA.glob("*.json"), *(ROOT / "validation").glob("*.csv"),
                    *(ROOT / "validation").glob("*.json"),
                    *(ROOT / "docs" / "figures" / "accuracy").glob("calibration*.csv"),
                    ROOT / "docs" / "figures" / "continuum" / "lattice_bias.csv"])
TABLES = [p for p in COMMITTED if p.suffix == ".csv" and p.name in schema.TABLES]


def _hashes() -> dict:
    return {str(p): hashlib.sha256(p.read_bytes()).hexdigest() for p in COMMITTED}


@pytest.fixture(autouse=True)
def committed_files_unchanged():
    """Every test here works on copies: the committed tables hash the same after it."""
    before = _hashes()
    yield
    assert _hashes() == before, "a test changed a committed validation file"


def test_the_committed_tables_pass_their_schema():
    import pandas as pd

    assert len(TABLES) >= 12
    for p in TABLES:
        got = schema.read_table(p)
        assert got.equals(pd.read_csv(p)), p        # read as pandas reads it, no number changed
    history.read(DATA)
    schema.transition_doc(schema.read_json(ROOT / "validation" / "unger_transition.json"), "t")


# --- the generator of damaged tables -----------------------------------------------------
def _cells(text: str):
    """``(line, start, end, column)`` of every cell of an unquoted CSV text (header excluded)."""
    lines = text.split("\n")
    header = lines[0].split(",")
    out, pos = [], len(lines[0]) + 1
    for n, line in enumerate(lines[1:], 2):
        if '"' not in line:
            start = pos
            for i, cell in enumerate(line.split(",")):
                out.append((n, start, start + len(cell), header[i] if i < len(header) else None))
                start += len(cell) + 1
        pos += len(line) + 1
    return out


def damaged(path: Path, rng: random.Random):
    """``(name, bytes)`` of damaged versions of the table at ``path`` that its schema refuses."""
    data = path.read_bytes()
    text = data.decode()
    spec = schema.TABLES[path.name]
    yield "empty", b""
    yield "random bytes", rng.randbytes(600)
    yield "NUL bytes", data[:40] + b"\x00" * 8 + data[48:]
    for _ in range(3):       # a high bit flipped: never UTF-8 text
        i = rng.randrange(len(data))
        yield f"high bit at {i}", data[:i] + bytes([data[i] ^ 0x80]) + data[i + 1:]
    cuts = [i for i in range(1, len(data)) if data[i - 1:i] != b"\n"]
    for i in sorted(rng.sample(cuts, 4)) + [len(data) - 1]:
        yield f"cut at {i} of {len(data)}", data[:i]
    for col in rng.sample(list(spec.required), min(3, len(spec.required))):
        import pandas as pd

        t = pd.read_csv(path).drop(columns=[col])
        yield f"no column {col}", t.to_csv(index=False).encode()
    cells = _cells(text)
    typed = [c for c in cells if spec.col(c[3]) is not None]
    for line, a, b, col in rng.sample(typed, min(6, len(typed))):
        kind = spec.col(col)
        if kind.kind == "str" and not kind.choices:
            continue
        bad = "abc" if kind.kind != "int" else rng.choice(["abc", "2.5", "1e400"])
        if kind.kind == "str":
            bad = "no such choice"
        yield f"{col} on line {line} = {bad!r}", (text[:a] + bad + text[b:]).encode()
        if not kind.blank:
            yield f"{col} on line {line} blank", (text[:a] + text[b:]).encode()
    numeric = [c for c in typed if spec.col(c[3]).kind in ("int", "float")
               and any(ch.isdigit() for ch in text[c[1]:c[2]])]
    for line, a, b, col in rng.sample(numeric, min(3, len(numeric))):
        i = next(j for j in range(a, b) if text[j].isdigit())   # '3' (0x33) -> 's' (0x73)
        yield (f"bit 6 of a digit of {col} on line {line}",
               (text[:i] + chr(ord(text[i]) ^ 0x40) + text[i + 1:]).encode())
    if spec.unique:
        lines = text.split("\n")
        yield "a repeated row", ("\n".join(lines[:2] + lines[1:])).encode()
    yield "a row of too many fields", (text.replace("\n", ",1\n", 2)).encode()


@pytest.mark.parametrize("path", TABLES, ids=lambda p: p.name)
def test_every_damaged_table_is_refused_in_one_line(path, tmp_path):
    rng = random.Random(path.name)
    n = 0
    for what, data in damaged(path, rng):
        copy = tmp_path / path.name
        copy.write_bytes(data)
        with pytest.raises(schema.SchemaError) as got:
            schema.read_table(copy)
        msg = str(got.value)
        assert "\n" not in msg and msg.startswith(str(copy)), (what, msg)
        assert copy.read_bytes() == data, what
        n += 1
    assert n >= 15


def _runs_copy(tmp_path: Path) -> Path:
    d = tmp_path / "src"
    shutil.copytree(DATA, d)
    return d


def test_the_campaign_refuses_a_damaged_runs_table_in_one_line(tmp_path, capsys):
    """``python -m validation.campaign fig5 --plan`` over every damage of fig5_runs.csv:
    status 2, one line naming the file, the file as it was, nothing else written."""
    d = _runs_copy(tmp_path)
    runs = d / "fig5_runs.csv"
    names = sorted(p.name for p in d.iterdir())
    for what, data in damaged(DATA / "fig5_runs.csv", random.Random(5)):
        runs.write_bytes(data)
        capsys.readouterr()
        status = campaign.main(["fig5", "--src", str(d), "--plan"])
        out, err = capsys.readouterr()
        assert status == 2, (what, out[-300:], err[-300:])
        assert len(err.strip().splitlines()) == 1 and "fig5_runs.csv" in err, (what, err)
        assert "Traceback" not in err and out == "", what
        assert runs.read_bytes() == data and sorted(p.name for p in d.iterdir()) == names


@pytest.mark.parametrize("case", ["text in split_radius", "blank replica", "random bytes"])
def test_the_campaign_command_gives_one_line_and_status_2(case, tmp_path):
    """The same as a command (a process of its own): no traceback."""
    d = _runs_copy(tmp_path)
    runs = d / "fig5_runs.csv"
    text = runs.read_text()
    lines = text.split("\n")
    cells = lines[1].split(",")
    if case == "random bytes":
        data = random.Random(1).randbytes(3000)
    else:
        cells[0 if case == "text in split_radius" else 4] = "abc" if "text" in case else ""
        data = "\n".join([lines[0], ",".join(cells)] + lines[2:]).encode()
    runs.write_bytes(data)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    got = subprocess.run([sys.executable, "-m", "validation.campaign", "fig5", "--src", str(d),
                          "--plan"], capture_output=True, text=True, env=env, cwd=ROOT,
                         timeout=120)
    assert got.returncode == 2, got.stderr
    assert len(got.stderr.strip().splitlines()) == 1 and "Traceback" not in got.stderr
    assert runs.read_bytes() == data


# --- history.json -------------------------------------------------------------------------
def _doc() -> dict:
    return json.loads((DATA / "history.json").read_text())


def _first(doc) -> tuple[dict, dict]:
    st = doc["states"]["before_regrade"]
    return st, st["values"]["tolerance_errs"]


def bad_histories():
    """``(name, document or bytes)``: history files the schema refuses."""
    def edit(f):
        d = _doc()
        f(d)
        return d

    yield "no states", edit(lambda d: d.pop("states"))
    yield "states a list", edit(lambda d: d.update(states=list(d["states"].values())))
    yield "a document that is a list", [1, 2]
    yield "a state that is a number", edit(lambda d: d["states"].update(before_regrade=3))
    yield "no values", edit(lambda d: _first(d)[0].pop("values"))
    yield "values a list", edit(lambda d: _first(d)[0].update(values=[1]))
    yield "no source", edit(lambda d: _first(d)[0].pop("source"))
    yield "no context", edit(lambda d: _first(d)[1].pop("context"))
    yield "a context and a path", edit(lambda d: _first(d)[1].update(path="a.b"))
    yield "a path into Markdown", edit(lambda d: (_first(d)[1].pop("context"),
                                                  _first(d)[1].update(path="claims[x].ours")))
    yield "no value", edit(lambda d: _first(d)[1].pop("value"))
    for v in ("abc", None, True, [1], {"a": 1}, "0.5"):
        yield f"value {v!r}", edit(lambda d, v=v: _first(d)[1].update(value=v))
    yield "a context that is a number", edit(lambda d: _first(d)[1].update(context=5))
    yield "a source that is a PNG", edit(lambda d: _first(d)[0].update(
        source="e9c43bb:docs/figures/validation/fig1.png"))
    yield "a value that is a list", edit(lambda d: _first(d)[0]["values"].update(x=[1]))
    yield "a bad value name", edit(lambda d: _first(d)[0]["values"].update({"a b": {}}))
    raw = (DATA / "history.json").read_bytes()
    yield "empty", b""
    yield "random bytes", random.Random(3).randbytes(500)
    for i in (1, len(raw) // 3, len(raw) // 2, len(raw) - 3):
        yield f"cut at {i}", raw[:i]
    for i in random.Random(4).sample(range(len(raw)), 3):
        yield f"high bit at {i}", raw[:i] + bytes([raw[i] ^ 0x80]) + raw[i + 1:]
    yield "nested deeply", b"[" * 100000


def _write(folder: Path, doc) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / "history.json"
    p.write_bytes(doc if isinstance(doc, bytes) else json.dumps(doc).encode())
    return p


def _tree(root: Path) -> dict:
    return {str(p.relative_to(root)): p.stat().st_size for p in root.rglob("*")}


def test_every_malformed_history_is_refused_in_one_line(tmp_path, capsys):
    n = 0
    for what, doc in bad_histories():
        folder = tmp_path / f"h{n}"
        p = _write(folder, doc)
        data = p.read_bytes()
        for argv in (["--src", str(folder)], ["--src", str(folder), "--check"]):
            capsys.readouterr()
            status = history.main(argv)
            out, err = capsys.readouterr()
            assert status == 2, (what, argv, out[-200:], err[-300:])
            assert len(err.strip().splitlines()) == 1 and "history.json" in err, (what, err)
            assert out == "", what
        assert p.read_bytes() == data
        n += 1
    assert n >= 30


#: History sources that are not a commit and a file of the repository.
BAD_SOURCES = [
    "--output={out}", "--output={out}:docs/validation.md", "-o{out}:docs/validation.md",
    "--no-index:docs/validation.md", "e9c43bb:--output={out}", "e9c43bb:-x.md",
    "e9c43bb:/etc/passwd.md", "e9c43bb:../outside.md", "e9c43bb:docs/../../outside.md",
    "e9c43bb:docs/validation.png", "e9c43bb:docs/validation", "e9c43bb:", ":docs/validation.md",
    "HEAD..e9c43bb:docs/validation.md", "e9c43bb:docs\\validation.md", "e9c43bb:docs/a\nb.md",
    " e9c43bb:docs/validation.md", "e9c43bb@{{1}}:docs/validation.md", "zz:docs/validation.md",
    "refs/heads/x.lock:docs/validation.md", "e9c43bb:docs//validation.md", 5, None,
]


@pytest.mark.parametrize("source", BAD_SOURCES)
def test_a_history_source_never_reaches_git_as_an_option(source, tmp_path, capsys):
    out = tmp_path / "written_by_git"
    spec = source.format(out=out) if isinstance(source, str) else source
    for where in ("state", "value"):
        doc = _doc()
        st, v = _first(doc)
        if where == "state":
            st["source"] = spec
        else:
            v["source"] = spec
        folder = tmp_path / where
        _write(folder, doc)
        before = _tree(tmp_path)
        status = history.main(["--src", str(folder), "--check"])
        err = capsys.readouterr().err
        assert status == 2 and len(err.strip().splitlines()) == 1, (spec, err)
        assert "source" in err, err
        assert not out.exists() and _tree(tmp_path) == before, spec
    commit, path = spec.split(":", 1) if isinstance(spec, str) and ":" in spec \
        else (str(spec), "x.md")
    try:   # git itself: refused, or (a ref name git does not know) not found
        assert schema.git_show(ROOT, commit, path) is None
    except schema.SchemaError:
        pass
    assert not out.exists()


def test_good_sources_are_read_from_git():
    assert schema.parse_source("e9c43bb:docs/validation.md") == ("e9c43bb", "docs/validation.md")
    assert schema.parse_source("aeabc36^:docs/figures/validation/fig3.json")[0] == "aeabc36^"
    assert schema.check_commit("main~2") == "main~2"
    head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "HEAD"], capture_output=True,
                          text=True)
    if head.returncode != 0:
        pytest.skip("not a git clone: git show cannot be checked")
    got = schema.git_show(ROOT, head.stdout.strip(), "validation/schema.py")
    assert got is not None and b"def git_show" in got
    assert schema.git_show(ROOT, "0" * 40, "validation/schema.py") is None


def test_the_check_reports_a_source_that_is_not_its_kind_there(tmp_path, capsys):
    """A .json source whose file at that commit is not JSON: a problem, no traceback."""
    doc = _doc()
    st, v = _first(doc)
    v.pop("context")
    v.update(path="a.b", source="e9c43bb:docs/figures/validation/fig5.csv")
    folder = tmp_path / "s"
    _write(folder, doc)
    head = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", "e9c43bb"],
                          capture_output=True)
    if head.returncode != 0:
        pytest.skip("the commits that history.json quotes are not in this clone")
    problems, _ = history.check(folder, ROOT)
    assert any("tolerance_errs" in p for p in problems)


# --- the other subprocesses -------------------------------------------------------------
def test_an_engine_never_gets_a_case_folder_as_an_option(tmp_path, monkeypatch):
    """``shearzone conformance check`` runs ``ENGINE CASE_DIR``: a folder named like an
    option reaches the engine as a path."""
    from shearzone_graph._conformance_engine import run_engine

    monkeypatch.chdir(tmp_path)
    (tmp_path / "-x").mkdir()
    got = run_engine([sys.executable, "-c", "import sys; print(sys.argv[1])"], "-x", 60, 10000)
    assert got.returncode == 0 and got.stdout.decode().strip() == os.path.join(".", "-x")


def test_a_baseline_commit_is_never_an_option(tmp_path):
    from benchmarks.transition import build_parser

    for bad in ("--output=" + str(tmp_path / "x"), "-p", "../../x", "a b", "HEAD..x"):
        with pytest.raises(SystemExit) as got:
            build_parser().parse_args(["--baseline", bad] if not bad.startswith("-")
                                      else [f"--baseline={bad}"])
        assert got.value.code == 2
    assert build_parser().parse_args(["--baseline", "e9c43bb"]).baseline == "e9c43bb"
    assert list(tmp_path.iterdir()) == []


# --- the page's own commands ------------------------------------------------------------
def bad_records():
    raw = (DATA / "fig1.json").read_bytes()
    yield "empty", b""
    yield "cut", raw[: len(raw) // 2]
    yield "a list", b"[1, 2]"
    yield "no form", json.dumps({k: v for k, v in json.loads(raw).items() if k != "form"}).encode()
    yield "claims a number", json.dumps(dict(json.loads(raw), claims=3)).encode()
    yield "random bytes", random.Random(9).randbytes(200)


def test_the_page_commands_refuse_a_damaged_table_or_record_in_one_line(tmp_path, capsys):
    """``python -m validation.report`` and ``validation.regrade`` over a copy of the data
    with a damaged fig1.csv or fig1.json: status 2, one line naming the file; the page and
    the data are not written."""
    from validation import regrade, report

    d = _runs_copy(tmp_path)
    docs = tmp_path / "docs"
    docs.mkdir()
    good_csv, good_json = (d / "fig1.csv").read_bytes(), (d / "fig1.json").read_bytes()
    cases = [("fig1.csv", what, data) for what, data in
             list(damaged(DATA / "fig1.csv", random.Random(2)))[:8]]
    cases += [("fig1.json", what, data) for what, data in bad_records()]
    for name, what, data in cases:
        (d / "fig1.csv").write_bytes(good_csv)
        (d / "fig1.json").write_bytes(good_json)
        (d / name).write_bytes(data)
        before = _tree(tmp_path)
        for cmd in (lambda: report.main(["--src", str(d), "--docs", str(docs),
                                         "--preamble", ""]),
                    lambda: regrade.main(["fig1", "--src", str(d), "--out", str(tmp_path / "o")])):
            capsys.readouterr()
            assert cmd() == 2, (name, what)
            err = capsys.readouterr().err
            assert len(err.strip().splitlines()) == 1 and name in err, (name, what, err)
            assert _tree(tmp_path) == before and (d / name).read_bytes() == data
