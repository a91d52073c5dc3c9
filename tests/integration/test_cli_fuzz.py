"""Every subcommand, fuzzed: hostile flags, hostile files, hostile output streams.

Each example runs ``shearzone ...`` with arguments drawn from each flag's kind (integers,
numbers, choices, names, paths) in their valid and hostile forms; the paths are drawn from
files that are devices, fifos, empty, huge, not UTF-8 or of another kind (a store where a
TOML file belongs, a checkpoint where JSON belongs, a folder, a path under a file). Whatever
it is given, a command must

* end with status 0, 1, 2, 130 or 143 (never a traceback, never a hang);
* say an error in one line on stderr (status 2: exactly one);
* write nothing outside the paths it was given, and change no input it was not asked to
  write over.

The output streams (closed, full, ASCII-only) need a real process each: the last test.
The quick form runs a bounded, derandomised set of examples (``--full``: many more).
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import logging
import os
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shearzone_graph.cli import main

REPO = Path(__file__).resolve().parents[2]
STATUSES = {0, 1, 2, 130, 143}

INTS = ["0", "-1", "1", "2", "3", "08", "1e3", "2.5", "nan", "abc", "", " 5", "0x10",
        "99999999999999999999999", "-99999999999999999999999", "٣"]
FLOATS = ["0", "1", "0.5", "0.43", "-0.1", "1.5", "nan", "inf", "-inf", "1e400", "abc", "",
          "1e-320", "0x1p-2", "1_0"]
WORDS = ["", "x", "-", "--", "'", "\x00", "é", "a b", "../..", "-v", "--help"]
ENGINES = ["scipy", "auto", "incremental", "dag", "dag-numba", "networkx", "warp", "SCIPY"]


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory):
    """Hostile and friendly files, made once: name -> path."""
    d = tmp_path_factory.mktemp("fixtures")
    f = {}

    def put(name, data):
        p = d / name
        p.write_bytes(data if isinstance(data, bytes) else data.encode())
        f[name] = p

    put("scene.toml", "[scene]\nR_s = 6\nH = 3\n[run]\nbands = 30\n")
    put("grid.toml", "[sweep]\nR_s = [5, 6]\nH = 3\nbands = 20\n")
    put("broken.toml", "[scene\n")
    put("latin1.toml", "[scene]\n# \xe9t\xe9\n".encode("latin-1"))
    put("empty.toml", "")
    put("empty", "")
    put("text.json", '{"a": 1}\n')
    put("nul.toml", b"[scene]\x00\x00")
    huge = d / "huge.toml"                       # sparse: 3 GB of nothing, no disk
    with open(huge, "wb") as fh:
        fh.truncate(3 * 2**30)
    f["huge.toml"] = huge
    fifo = d / "fifo"
    os.mkfifo(fifo)
    f["fifo"] = fifo
    (d / "folder").mkdir()
    f["folder"] = d / "folder"
    (d / "full_folder").mkdir()
    (d / "full_folder" / "mine.txt").write_text("mine\n")
    f["full_folder"] = d / "full_folder"
    f["under_a_file"] = f["empty"] / "x"
    (d / "link.toml").symlink_to("scene.toml")       # an input under another name
    f["link.toml"] = d / "link.toml"
    # a store and a checkpoint, made by the commands themselves
    store = d / "store.sqlite"
    grid = f["grid.toml"]
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        assert main(["sweep", str(grid), "--store", str(store), "-q"]) == 0
        assert main(["run", "--split-radius", "5", "--fill-height", "3", "--bands", "20",
                     "--replicas", "1", "--out", str(d / "ck_run"), "--checkpoint",
                     str(d / "ck.npz"), "-q", "--no-figure"]) == 0
        corpus = d / "corpus"
        assert main(["conformance", "export", str(corpus), "--quick", "-q"]) == 0
    logging.getLogger().handlers.clear()
    # a small corpus: three cases
    import json

    meta = json.loads((corpus / "corpus.json").read_text())
    meta["cases"] = meta["cases"][:3]
    (corpus / "corpus.json").write_text(json.dumps(meta))
    f["store.sqlite"], f["ck.npz"], f["corpus"] = store, d / "ck.npz", corpus
    f["png"] = d / "ck_run" / "figure.png" if (d / "ck_run" / "figure.png").exists() else store
    for name in ("/dev/null", "/dev/zero", "/dev/full"):
        f[name] = Path(name)
    return f


def _paths(fixtures, new: bool = True):
    names = sorted(fixtures)
    fresh = ["new_out", "new/deeper/out", "out.csv", "out.parquet", "x.json", "ck2.npz",
             "s2.sqlite"] if new else []
    return st.sampled_from(names + [f"@{n}" for n in fresh])


def _ints(valid):
    return st.sampled_from(INTS + list(valid))


def _floats(valid):
    return st.sampled_from(FLOATS + list(valid))


def _flags(draw, spec, fixtures):
    """Draw a subset of ``spec`` (flag -> strategy), each flag once, in any order."""
    argv = []
    for flag in draw(st.permutations(sorted(spec)))[:draw(st.integers(0, 4))]:
        value = spec[flag]
        argv += [flag] if value is None else [flag, draw(value)]
    return argv


@st.composite
def commands(draw, fixtures):
    """``(argv, named)``: a command line, and the paths it names (``@x`` = a fresh path)."""
    p = _paths(fixtures)
    sub = draw(st.sampled_from(["run", "run", "sweep", "export", "continuum", "conformance",
                                "tools", "junk"]))
    if sub == "run":
        spec = {"--split-radius": _ints(["4", "6", "8"]), "--fill-height": _ints(["2", "4"]),
                "--disorder": _floats(["0", "1", "0.5"]),
                "--stencil": st.sampled_from(["8", "16", "12", "x"]),
                "--paths": st.sampled_from(["free", "directed", "bent", ""]),
                "--cost-rule": st.sampled_from(["midpoint", "arrival", "x"]),
                "--refresh": st.sampled_from(["nn", "nnn", "path", "all"]),
                "--margin": _ints(["1", "3"]), "--outer-radius": _ints(["9", "20"]),
                "--bands": _ints(["10", "40"]), "--seed": _ints(["7"]),
                "--engine": st.sampled_from(ENGINES), "--replicas": _ints(["1", "2"]),
                "--jobs": st.sampled_from(["1", "0", "-1", "x"]), "--checkpoint": p,
                "--json": p, "--out": p, "-c": p, "--no-figure": None, "-q": None,
                "--long": None}
        argv = ["run", "--split-radius", "6", "--fill-height", "3", "--bands", "30",
                "--out", "@run_out"] + _flags(draw, spec, fixtures)
        if draw(st.integers(0, 3)) == 0:   # an output at the input: refused, input unchanged
            one = st.sampled_from(["scene.toml", "link.toml"])
            argv += [draw(st.sampled_from(["--json", "--checkpoint"])), draw(one), "-c",
                     draw(one)]
    elif sub == "sweep":
        argv = ["sweep", draw(p)] + _flags(draw, {
            "--store": p, "--jobs": st.sampled_from(["1", "0", "x", "-2"]), "--dry-run": None,
            "-q": None, "--scheduler": st.sampled_from(["tcp://127.0.0.1:1", "", "junk"])},
            fixtures)
    elif sub == "export" and draw(st.integers(0, 3)) == 0:   # the table at the store
        argv = ["export", "store.sqlite", "-o", "store.sqlite", "--format", "csv"]
    elif sub == "export":
        argv = ["export", draw(p)] + _flags(draw, {
            "-o": p, "--format": st.sampled_from(["csv", "parquet", "xls"]),
            "--replicas": None, "-q": None}, fixtures)
    elif sub == "continuum":
        argv = ["continuum"] + _flags(draw, {
            "--out": p, "--min": _floats(["0.2"]), "--max": _floats(["0.3"]),
            "--num": st.sampled_from(["1", "0", "-1", "x", "100000000000"]),
            "--jobs": st.sampled_from(["1", "0", "x"]), "-q": None}, fixtures)
        if "--num" not in argv:
            argv += ["--num", "1"]
    elif sub == "conformance":
        action = draw(st.sampled_from(["export", "check", "frob", ""]))
        argv = ["conformance", action, draw(p)] + _flags(draw, {
            "--quick": None, "-q": None,
            "--command": st.sampled_from(["false", "true", "", "'open", "no-such-engine-x",
                                          "/dev/null", f"{sys.executable} -c 'print(1)'",
                                          f"{sys.executable} -c 'import sys; "
                                          f"sys.stdout.buffer.write(bytes([255]))'"]),
            "--timeout": _floats(["2"])}, fixtures)
    elif sub == "tools":
        argv = draw(st.sampled_from([["validate", "list"], ["validate", "run", "nope"],
                                     ["validate", "run", "fig1", "--jobs", "0"],
                                     ["validate", "--bogus"], ["bench", "--sizes", "0"],
                                     ["bench", "--bogus"], ["validate", "run", "fig1", "--out",
                                                            "@under_a_file"]]))
    else:
        argv = draw(st.lists(st.sampled_from(WORDS + ["run", "--version", "-h"]), max_size=3))
    return argv


def _read_only(argv) -> set[Path]:
    """The paths a command only reads: ``-c``'s, a sweep's grid, an export's store. They
    must come out unchanged whatever else names them (an output at one is refused)."""
    given = [v for flag, v in zip(argv, argv[1:]) if flag == "-c"]
    out = {Path(given[-1])} if given else set()     # argparse keeps the last
    if argv[:1] in (["sweep"], ["export"]) and len(argv) > 1:
        out.add(Path(argv[1]))
    return out


def _resolve(argv, fixtures, scratch):
    out, named = [], set()
    for a in argv:
        if a.startswith("@"):
            name = a[1:]
            p = fixtures[name] if name in fixtures else scratch / name
            out.append(str(p))
            named.add(Path(str(p)))
        elif a in fixtures:
            out.append(str(fixtures[a]))
            named.add(Path(str(fixtures[a])))
        else:
            out.append(a)
    # the paths a command names by default: run's --out out/run, validate's out/validation
    named |= {scratch / "out" / "run", scratch / "out" / "validation"}
    return out, named


def _tree(*roots):
    seen = {}
    for root in roots:
        for dirpath, dirnames, filenames in os.walk(root):
            for n in dirnames + filenames:
                p = Path(dirpath) / n
                try:
                    st_ = p.lstat()
                except OSError:
                    continue
                if Path(dirpath, n).is_file() and st_.st_size < 2**24:
                    seen[p] = hashlib.sha256(p.read_bytes()).hexdigest()
                else:
                    seen[p] = "node"
    return seen


def _inside(p: Path, named: set[Path]) -> bool:
    """``p`` is a named path, inside one, or a folder made on the way to one."""
    return any(p == n or n in p.parents or p in n.parents for n in named)


def _check(argv, rc, err, before, after, named):
    where = f"$ shearzone {shlex.join(argv)}\n{err}"
    assert rc in STATUSES, where
    assert "Traceback" not in err, where
    lines = [ln for ln in err.splitlines() if not ln.startswith(("estimate ", "warning"))]
    if rc == 2:
        assert len(lines) == 1 and lines[0].startswith("shearzone"), where
    elif rc == 1:
        assert len(lines) <= 1, where
    for p in set(after) - set(before):
        assert _inside(p, named), f"{p} was written, but the command names no such path\n{where}"
    for p, h in before.items():
        if not _inside(p, named):
            assert after.get(p) == h, f"{p} changed or went, but was not named\n{where}"
    for p in _read_only(argv):
        if p in before:
            assert after.get(p) == before[p], f"{p} is read by the command, and changed\n{where}"


def _checkout_state() -> list[str]:
    """What git sees in the checkout, ignored files included (an ``out/`` written into the
    source tree shows), but for byte code and caches, which other tests write meanwhile."""
    lines = subprocess.run(["git", "status", "--porcelain", "--ignored"], cwd=REPO,
                           capture_output=True, text=True).stdout.splitlines()
    return [ln for ln in lines if not ln.rstrip("/").endswith(("__pycache__", ".hypothesis",
                                                                ".egg-info"))]


def _max_examples(request):
    return 400 if request.config.getoption("--full") else 50


@pytest.mark.slow
def test_every_subcommand_survives_hostile_arguments_and_files(fixtures, tmp_path, request,
                                                               monkeypatch, capfd):
    scratch = tmp_path / "cwd"
    scratch.mkdir()
    monkeypatch.chdir(scratch)
    fixture_dir = fixtures["scene.toml"].parent
    repo_before = _checkout_state()

    seen = set()

    @settings(max_examples=_max_examples(request), deadline=None, derandomize=True,
              database=None, suppress_health_check=list(HealthCheck))
    @given(commands(fixtures))
    def one(argv):
        argv, named = _resolve(argv, fixtures, scratch)
        before = _tree(scratch, fixture_dir)
        capfd.readouterr()
        rc = main(argv)       # the tools (validate, bench) print from their own process
        err = capfd.readouterr().err
        logging.getLogger().handlers.clear()
        seen.add(rc)
        _check(argv, rc, err, before, _tree(scratch, fixture_dir), named)

    one()
    assert {0, 2} <= seen, f"the fuzzer reached only statuses {sorted(seen)}"
    assert _checkout_state() == repo_before, "the checkout changed"


@pytest.mark.parametrize("stream", ["closed", "full", "ascii"])
@pytest.mark.parametrize("argv", [["run", "--split-radius", "6", "--fill-height", "3",
                                   "--bands", "30", "--replicas", "1", "--no-figure"],
                                  ["export", "STORE"], ["continuum", "--help"],
                                  ["sweep", "GRID", "--store", "STORE", "--dry-run"],
                                  ["conformance", "check", "CORPUS", "--command", "false"],
                                  ["run", "--bogus"]])
def test_output_streams_that_are_closed_full_or_ascii_only(fixtures, tmp_path, stream, argv):
    argv = [{"STORE": str(fixtures["store.sqlite"]), "GRID": str(fixtures["grid.toml"]),
             "CORPUS": str(fixtures["corpus"])}.get(a, a) for a in argv]
    if argv[0] == "run":
        argv += ["--out", str(tmp_path / "o")]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    kw = dict(cwd=tmp_path, env=env, stderr=subprocess.PIPE, timeout=300)
    cmd = [sys.executable, "-m", "shearzone_graph.cli", *argv]
    if stream == "closed":
        proc = subprocess.run(cmd, stdout=None, pass_fds=(), close_fds=True,
                              preexec_fn=lambda: os.close(1), **kw)
    elif stream == "full":
        with open("/dev/full", "wb") as full:
            proc = subprocess.run(cmd, stdout=full, **kw)
    else:
        env["PYTHONIOENCODING"] = "ascii"
        env["LC_ALL"] = "C"
        proc = subprocess.run(cmd, stdout=subprocess.PIPE, **kw)
    err = proc.stderr.decode("utf-8", "replace")
    assert proc.returncode in STATUSES, err
    assert proc.returncode != -signal.SIGPIPE, err
    assert "Traceback" not in err and "Exception ignored" not in err, err
    assert len(err.splitlines()) <= 1 or proc.returncode == 0, err
    if argv[0] == "run" and argv[1] != "--bogus":
        assert (tmp_path / "o" / "result.json").exists()   # the work is kept, whatever stdout is
