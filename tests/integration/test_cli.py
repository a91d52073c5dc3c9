"""The ``shearzone`` command end to end: outputs that match the API, and bad input refused."""

import csv
import json
import time
import re
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import shearzone_graph
from shearzone_graph import Scene, simulate
from shearzone_graph.cli import DEFAULT_SCENE, DEFAULT_HEIGHT_RATIO, NUMBER_KEYS, main
from shearzone_graph.config import DEFAULT_SEED, run_config

REPO = Path(shearzone_graph.__file__).resolve().parents[1]
SMALL = ["--split-radius", "12", "--fill-height", "6", "--disorder", "0.5", "--bands", "200",
         "--seed", "3", "--replicas", "1"]   # one run, compared with simulate() (replicas: test_stats_cli.py)


def _same(a, b):
    """JSON numbers against the API's: NaN is written as null."""
    if b is None or (isinstance(b, float) and np.isnan(b)):
        return a is None
    return a == pytest.approx(b, rel=1e-12, abs=1e-12)


@pytest.fixture(scope="module")
def small_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    rc = main(["run", *SMALL, "--out", str(out / "o"), "--json", str(out / "n.json"), "-q"])
    assert rc == 0
    api = simulate(Scene(12, 6, disorder=0.5), bands=200, rng=3, progress=False)
    return out, api


def test_run_writes_json_csv_png_matching_the_api(small_run):
    out, api = small_run
    nums = json.loads((out / "n.json").read_text())
    assert nums["scene"] == api.scene.to_dict()
    s = api.summary()
    for k in NUMBER_KEYS:
        assert _same(nums[k], s[k]), k
    assert nums["bands"] == 200 and nums["seed"] == api.seed
    res = json.loads((out / "o" / "result.json").read_text())
    np.testing.assert_array_equal(np.array(res["omega"], dtype=float), api.omega)
    np.testing.assert_array_equal(np.array(res["occurrence"], dtype=float), api.occurrence)
    assert res["config"]["scene"] == api.scene.to_dict()
    assert res["config"]["sources"]["flags"]["disorder"] == 0.5
    assert res["burn_in"] == api.burn_in
    for k in NUMBER_KEYS:
        assert _same(res["summary"][k], s[k]), k
    with open(out / "o" / "surface_profile.csv") as fh:
        rows = list(csv.DictReader(fh))
    np.testing.assert_array_equal([float(r["omega"]) for r in rows], api.omega[:, -1])
    with open(out / "o" / "axis_profile.csv") as fh:
        rows = list(csv.DictReader(fh))
    np.testing.assert_array_equal([float(r["omega"]) for r in rows], api.omega[0, :])
    with open(out / "o" / "bands.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 200
    np.testing.assert_allclose([float(r["cost"]) for r in rows], api.costs, rtol=1e-15)
    assert sum(int(r["retained"]) for r in rows) == 200 - api.burn_in
    png = (out / "o" / "figure.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_default_scene():
    cfg = run_config(defaults=DEFAULT_SCENE, default_height_ratio=DEFAULT_HEIGHT_RATIO)
    assert (cfg.scene.split_radius, cfg.scene.fill_height, cfg.scene.disorder, cfg.bands,
            cfg.seed, cfg.engine) == (60, 30, 0.5, 3000, DEFAULT_SEED, "scipy")
    cfg = run_config(overrides={"split_radius": 90}, defaults=DEFAULT_SCENE,
                     default_height_ratio=DEFAULT_HEIGHT_RATIO)
    assert cfg.scene.fill_height == 45


def test_flags_override_the_scene_file(tmp_path, capsys):
    f = tmp_path / "scene.toml"
    f.write_text('[scene]\nR_s = 12\nH = 6\nalpha = 0.3\npaths = "directed"\n\n'
                 '[run]\nbands = 50\nseed = 9\nengine = "dag"\n')
    out = tmp_path / "o"
    assert main(["run", "-c", str(f), "--disorder", "0.6", "--out", str(out), "--no-figure",
                 "--replicas", "1"]) == 0
    printed = capsys.readouterr().out
    assert "alpha = 0.6" in printed and "burn-in" in printed and "bands/s" in printed
    cfg = json.loads((out / "result.json").read_text())["config"]
    assert cfg["scene"]["disorder"] == 0.6 and cfg["scene"]["paths"] == "directed"
    assert (cfg["bands"], cfg["seed"], cfg["engine"]) == (50, 9, "dag")
    assert cfg["sources"]["file"] == str(f.resolve())
    assert not (out / "figure.png").exists()


def test_quiet_and_no_progress_bar_off_a_terminal(tmp_path, capfd):
    assert main(["run", *SMALL, "--out", str(tmp_path / "o"), "--no-figure"]) == 0
    out, err = capfd.readouterr()
    assert "R_c =" in out and err == ""  # stderr is not a terminal: no tqdm bar
    assert main(["run", *SMALL, "--out", str(tmp_path / "o"), "--no-figure", "-q"]) == 0
    assert capfd.readouterr() == ("", "")


def test_checkpoint_resume_equals_straight_run(tmp_path):
    ck = tmp_path / "run.ckpt.npz"
    base = ["--split-radius", "12", "--fill-height", "6", "--seed", "4", "--no-figure", "-q"]
    assert main(["run", *base, "--bands", "120", "--checkpoint", str(ck),
                 "--out", str(tmp_path / "a")]) == 0
    assert main(["run", *base, "--bands", "300", "--checkpoint", str(ck),
                 "--out", str(tmp_path / "a")]) == 0
    assert main(["run", *base, "--bands", "300", "--out", str(tmp_path / "b"),
                 "--replicas", "1"]) == 0
    a = json.loads((tmp_path / "a" / "result.json").read_text())
    b = json.loads((tmp_path / "b" / "result.json").read_text())
    assert a["bands"] == 300 and a["omega"] == b["omega"]
    assert main(["run", *base, "--disorder", "0.3", "--bands", "300", "--checkpoint", str(ck),
                 "--out", str(tmp_path / "c")]) == 2


# --- bad input --------------------------------------------------------------------------------
BAD = [
    (["--disorder", "1.5"], "disorder", "1.5"),
    (["--fill-height", "0"], "fill_height", "0"),
    (["--split-radius", "-3"], "split_radius", "-3"),
    (["--engine", "warp"], "engine", "warp"),
    (["--paths", "bent"], "paths", "bent"),
    (["--cost-rule", "sideways"], "cost_rule", "sideways"),
    (["--refresh", "all"], "refresh", "all"),
    (["--stencil", "12"], "stencil", "12"),
    (["--disorder", "lots"], "--disorder", "lots"),
    (["--bands", "0"], "bands", "0"),
    (["--engine", "dag"], "dag", "directed"),
    (["--paths", "directed", "--margin", "5"], "margin=5", "directed"),
    (["--paths", "directed", "--outer-radius", "20"], "outer_radius=20", "directed"),
]


def _check_refused(rc, err, *words):
    assert rc == 2
    assert err.count("\n") == 1, err  # one line
    assert "Traceback" not in err
    for w in words:
        assert w in err, (w, err)


@pytest.fixture
def existing_out(tmp_path):
    """An output folder holding an earlier result, which bad input must leave alone."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "result.json").write_text('{"earlier": true}\n')
    return out


@pytest.mark.parametrize("flags, field, value", BAD)
def test_bad_flag_exits_2_naming_field_and_value(flags, field, value, existing_out, capsys):
    rc = main(["run", *SMALL[:6], *flags, "--out", str(existing_out),
               "--json", str(existing_out / "n.json")])
    _check_refused(rc, capsys.readouterr().err, field, value)
    assert sorted(os.listdir(existing_out)) == ["result.json"]
    assert (existing_out / "result.json").read_text() == '{"earlier": true}\n'


@pytest.mark.parametrize("text, words", [
    ("[scene\nR_s = 3\n", ("malformed TOML", "line 1")),
    ("[scene]\nR_s = 10\nH = 5\nalpha = 1.5\n", ("disorder", "1.5")),
    ("[scene]\nR_s = 10\nH = 5\nwidth = 2\n", ("unknown field", "width")),
    ('[scene]\nR_s = 10\nH = 5\n[run]\nengine = "warp"\n', ("engine", "warp")),
    ("[scene]\nR_s = 10\nH = 5\n[physics]\nx = 1\n", ("unknown table", "physics")),
])
def test_bad_scene_file(tmp_path, existing_out, capsys, text, words):
    f = tmp_path / "scene.toml"
    f.write_text(text)
    rc = main(["run", "-c", str(f), "--out", str(existing_out)])
    _check_refused(rc, capsys.readouterr().err, *words)
    assert sorted(os.listdir(existing_out)) == ["result.json"]


def test_unwritable_output_folder(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("keep me\n")
    rc = main(["run", *SMALL, "--out", str(blocker / "sub")])
    _check_refused(rc, capsys.readouterr().err, "--out", str(blocker / "sub"))
    rc = main(["run", *SMALL, "--out", str(blocker)])
    _check_refused(rc, capsys.readouterr().err, "--out", "not a folder")
    rc = main(["run", *SMALL, "--out", str(tmp_path / "o"), "--json", str(blocker / "n.json")])
    _check_refused(rc, capsys.readouterr().err, "--json")
    assert blocker.read_text() == "keep me\n"
    assert not (tmp_path / "o").exists()  # refused before the output folder was made


def test_bad_sweep_inputs(tmp_path, capsys):
    g = tmp_path / "g.toml"
    g.write_text("[sweep]\nR_s = [10, -3]\nH = 5\n")
    rc = main(["sweep", str(g), "--store", str(tmp_path / "s.sqlite")])
    _check_refused(rc, capsys.readouterr().err, "split_radius", "-3")
    g.write_text("[sweep\n")
    rc = main(["sweep", str(g), "--store", str(tmp_path / "s.sqlite")])
    _check_refused(rc, capsys.readouterr().err, "malformed TOML")
    assert not (tmp_path / "s.sqlite").exists()
    g.write_text("[sweep]\nR_s = 10\nH = 5\n")
    rc = main(["sweep", str(g), "--jobs", "0"])
    _check_refused(rc, capsys.readouterr().err, "--jobs", "0")
    rc = main(["sweep", str(g), "--jobs", "2", "--scheduler", "tcp://x:1"])
    _check_refused(rc, capsys.readouterr().err, "--scheduler")


def test_console_script_path_has_no_traceback(tmp_path):
    """The real process: status 2, one line on stderr, nothing on stdout."""
    env = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    p = subprocess.run([sys.executable, "-m", "shearzone_graph.cli", "run", "--disorder", "1.5",
                        "--out", str(tmp_path / "o")], capture_output=True, text=True, env=env,
                       timeout=60)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr == "shearzone run: error: scene: disorder must be in [0, 1], got 1.5\n"
    assert not (tmp_path / "o").exists()


# --- other subcommands ------------------------------------------------------------------------
def test_sweep_dry_run_and_rerun(tmp_path, capsys):
    g = tmp_path / "g.toml"
    g.write_text('[sweep]\nR_s = 10\nheight_ratio = [0.4, 0.6]\nbands = 40\nreplicas = 2\n'
                 'store = "runs.sqlite"\n')
    assert main(["sweep", str(g), "--dry-run"]) == 0
    assert "4 runs planned: 0 stored, 4 to run" in capsys.readouterr().out
    assert main(["sweep", str(g), "--jobs", "1"]) == 0
    assert (tmp_path / "runs.sqlite").exists()  # the grid's store, beside the grid
    assert "done 4, skipped 0, failed 0" in capsys.readouterr().out
    assert main(["sweep", str(g), "--jobs", "1"]) == 0
    assert "done 0, skipped 4, failed 0" in capsys.readouterr().out


@pytest.fixture(scope="module")
def transition():
    """The continuum transition, computed once in this process (the command reuses it)."""
    from shearzone_graph.continuum import unger_transition

    return unger_transition()


def test_continuum_task_computes_the_transition_or_a_height(transition):
    from shearzone_graph.cli.continuum import continuum_task
    from shearzone_graph.continuum import unger_curves

    assert continuum_task(None) == transition
    got, want = continuum_task(0.8), tuple(unger_curves([0.8]).iloc[0])
    assert got[-1] == want[-1] == "closed"
    np.testing.assert_array_equal(got[:-1], want[:-1])


def test_continuum_subcommand_equals_the_api(tmp_path, capsys, transition):
    from shearzone_graph.continuum import unger_curves

    import pandas as pd

    out = tmp_path / "curves.csv"
    # a pool of two computes what one process computes
    assert main(["continuum", "--out", str(out), "--num", "3", "--min", "0.3", "--max", "0.9",
                 "--jobs", "2"]) == 0
    got = pd.read_csv(out)
    pd.testing.assert_frame_equal(got, unger_curves([0.3, 0.6, 0.9]), check_exact=False,
                                  rtol=1e-15)
    t = transition
    assert capsys.readouterr().out.splitlines()[-1] == (
        f"wrote 3 rows to {out}; switch H/R_s = {t.switch:.6f}, hysteresis "
        f"[{t.closed_appears:.6f}, {t.open_vanishes:.6f}]")


@pytest.mark.parametrize("flags, words", [
    (["--num", "-3"], ("--num", "-3")),
    (["--num", "0"], ("--num", "0")),
    (["--num", "1e9"], ("--num", "1e9")),
    (["--min", "-1"], ("--min", "-1")),
    (["--min", "nan"], ("--min", "nan")),
    (["--max", "inf"], ("--max", "inf")),
    (["--max", "40"], ("--max", "40")),
    (["--min", "2", "--max", "1"], ("--min 2", "--max 1", "reversed")),
    (["--min", "0.5", "--max", "0.5", "--num", "4"], ("empty range", "--num 1")),
    (["--jobs", "0"], ("--jobs", "0")),
])
def test_continuum_bad_numbers(tmp_path, capsys, flags, words):
    out = tmp_path / "c.csv"
    rc = main(["continuum", "--out", str(out), *flags])
    _check_refused(rc, capsys.readouterr().err, *words)
    assert not out.exists()


def test_continuum_bad_paths(tmp_path, capsys, transition):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    rc = main(["continuum", "--out", str(blocker / "c.csv"), "--num", "2"])
    _check_refused(rc, capsys.readouterr().err, "--out", "a_file")
    rc = main(["continuum", "--out", str(tmp_path / "c.xlsx"), "--num", "2"])
    _check_refused(rc, capsys.readouterr().err, "--out", ".xlsx", ".csv")
    rc = main(["continuum", "--out", str(tmp_path), "--num", "2"])
    _check_refused(rc, capsys.readouterr().err, "--out")
    assert sorted(os.listdir(tmp_path)) == ["a_file"]
    # one height is a range too
    assert main(["continuum", "--out", str(tmp_path / "one.csv"), "--min", "0.5", "--max",
                 "0.5", "--num", "1", "--jobs", "1", "-q"]) == 0
    assert len((tmp_path / "one.csv").read_text().splitlines()) == 2


def test_bench_subcommand_passes_through(tmp_path, capfd):
    """The arguments, the program name and the exit status go through (the benchmark itself
    runs in tests/integration/test_benchmarks.py)."""
    assert main(["bench", "--help"]) == 0
    assert capfd.readouterr().out.startswith("usage: shearzone bench ")
    rc = main(["bench", "--sizes", "0", "--out", str(tmp_path / "b")])
    _check_refused(rc, capfd.readouterr().err, "shearzone bench: error:", "--sizes", "0")
    assert not (tmp_path / "b").exists()


def test_tools_resolve_relative_paths_against_the_users_folder(tmp_path, monkeypatch, capfd):
    """``shearzone bench/validate --out REL`` write into the folder the command is typed in,
    and their "checked before any work" looks there; a folder named like the tool in the
    user's folder does not shadow the checkout's."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "benchmarks").mkdir()               # the user's own folder of that name
    (tmp_path / "benchmarks" / "__main__.py").write_text("raise SystemExit(99)\n")
    before = sorted(p.name for p in REPO.iterdir())
    assert main(["bench", "--quick", "--sizes", "10", "--out", "o/b"]) == 0
    assert "wrote o/b/bench_engines.json" in capfd.readouterr().out
    assert json.loads((tmp_path / "o" / "b" / "bench_engines.json").read_text())
    (tmp_path / "blocker").write_text("keep\n")
    rc = main(["validate", "run", "fig1", "--out", "blocker/v"])
    _check_refused(rc, capfd.readouterr().err, "--out", "blocker")
    assert sorted(p.name for p in REPO.iterdir()) == before


def test_help_and_version(capsys):
    assert main(["--version"]) == 0
    assert shearzone_graph.__version__ in capsys.readouterr().out
    assert main(["run", "--help"]) == 0
    helptext = capsys.readouterr().out
    for flag in ("--split-radius", "--fill-height", "--disorder", "--paths", "--cost-rule",
                 "--stencil", "--bands", "--seed", "--engine", "--json", "--out"):
        assert flag in helptext
    assert main([]) == 2


def test_validate_runs_the_checkouts_validation_in_a_subprocess(capfd):
    assert main(["validate", "list"]) == 0
    assert "fig2" in capfd.readouterr().out
    assert main(["validate", "--help"]) == 0
    assert capfd.readouterr().out.startswith("usage: shearzone validate ")
    assert main(["validate", "run", "nope"]) == 2
    assert capfd.readouterr().err == ("shearzone validate: error: unknown entry 'nope'; see "
                                      "'shearzone validate list'\n")


def test_validate_bad_arguments(capfd):
    for flags, words in ((["run", "fig1", "--jobs", "0"], ("--jobs", "0")),
                         (["run", "fig1", "--form", "huge"], ("--form", "huge"))):
        _check_refused(main(["validate", *flags]), capfd.readouterr().err, *words)


def test_validate_unwritable_out_is_refused_before_any_run(tmp_path, capfd):
    blocker = tmp_path / "a_file"
    blocker.write_text("keep\n")
    rc = main(["validate", "run", "fig1", "--out", str(blocker / "v")])
    _check_refused(rc, capfd.readouterr().err, "--out", "a_file")
    assert blocker.read_text() == "keep\n"


def test_tools_need_a_checkout(monkeypatch, capsys):
    from shearzone_graph.cli import tools

    monkeypatch.setattr(tools, "checkout", lambda tool: None)
    for cmd in ("validate", "bench"):
        rc = main([cmd, "list"])
        err = capsys.readouterr().err
        _check_refused(rc, err, f"shearzone {cmd}: error: no checkout")


def test_usage_lines_say_what_the_user_types(capsys):
    for cmd in ("run", "sweep", "export", "continuum"):
        assert main([cmd, "--help"]) == 0
        assert capsys.readouterr().out.startswith(f"usage: shearzone {cmd} ")
    assert main(["--help"]) == 0
    helptext = capsys.readouterr().out
    assert helptext.startswith("usage: shearzone ")
    for cmd in ("run", "sweep", "export", "continuum", "conformance", "validate", "bench"):
        assert re.search(rf"^    {cmd} +\S", helptext, re.M), cmd


# --- impossible fits, checkpoints ---------------------------------------------------------------
def test_an_impossible_fit_is_printed_as_no_number_with_its_reason(tmp_path, capsys):
    """A directed alpha = 0 scene whose axis profile never crosses 1/2: the erf's centre
    would lie above the surface. It is printed as '-' with the reason, and is null in JSON."""
    rc = main(["run", "--split-radius", "30", "--fill-height", "20", "--disorder", "0",
               "--paths", "directed", "--bands", "300", "--seed", "1", "--replicas", "1", "--out",
               str(tmp_path / "o"), "--json", str(tmp_path / "n.json")])
    assert rc == 0
    axis = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("axis ")][0]
    assert axis.startswith("axis     h_top = -   W_c = -   [at_boundary: fitted h_top = ")
    assert "lies outside the lattice (0 <= h <= 20); no fit]" in axis
    nums = json.loads((tmp_path / "n.json").read_text())
    assert nums["h_top"] is None and nums["W_c"] is None and nums["axis_status"] == "at_boundary"
    png = (tmp_path / "o" / "figure.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"


def test_checkpoint_bands_are_the_total_and_the_engine_is_the_one_used(tmp_path, capsys):
    ck = tmp_path / "run.ckpt"
    base = ["--split-radius", "12", "--fill-height", "6", "--seed", "4", "--no-figure",
            "--checkpoint", str(ck), "--out", str(tmp_path / "o")]
    assert main(["run", *base, "--bands", "150", "-q"]) == 0
    assert main(["run", *base, "--bands", "100", "--engine", "networkx"]) == 0
    out = capsys.readouterr().out
    assert "150 bands" in out and "engine scipy" in out
    assert ("note     the checkpoint already holds 150 bands, more than the 100 asked for; "
            "none were run") in out
    res = json.loads((tmp_path / "o" / "result.json").read_text())
    assert res["bands"] == 150 and res["engines"] == {"scipy": 150}


@pytest.mark.parametrize("content", [b"", b"junk\n" * 10, b"PK\x03\x04garbage",
                                     b"\x93NUMPY\x01\x00v\x00{'descr': '|O', 'fortran_order': "
                                     b"False, 'shape': (1,), }"])
def test_a_junk_checkpoint_gets_one_line_and_is_never_unpickled(tmp_path, capsys, content):
    ck = tmp_path / "junk.ckpt"
    ck.write_bytes(content)
    rc = main(["run", *SMALL, "--checkpoint", str(ck), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    _check_refused(rc, err, "--checkpoint", str(ck))
    assert "pickle" not in err
    assert ck.read_bytes() == content and not (tmp_path / "o").exists()


def test_export_refuses_what_it_cannot_write(tmp_path, capsys):
    g = tmp_path / "g.toml"
    g.write_text("[sweep]\nR_s = 8\nH = 4\nbands = 20\n")
    store = tmp_path / "s.sqlite"
    assert main(["sweep", str(g), "--store", str(store), "--jobs", "1", "-q"]) == 0
    for name in ("x.xlsx", "x", "x.json"):
        rc = main(["export", str(store), "--out", str(tmp_path / name)])
        _check_refused(rc, capsys.readouterr().err, "--out", ".csv or .parquet")
        assert not (tmp_path / name).exists()
    rc = main(["export", str(store), "--out", str(tmp_path / "no" / "x.csv"), "--format",
               "bogus"])
    _check_refused(rc, capsys.readouterr().err, "--format", "bogus")
    rc = main(["export", str(tmp_path / "missing.sqlite")])
    _check_refused(rc, capsys.readouterr().err, "missing.sqlite", "does not exist")
    # an explicit --format names the format whatever the suffix says
    assert main(["export", str(store), "--out", str(tmp_path / "t.txt"), "--format", "csv",
                 "-q"]) == 0
    assert (tmp_path / "t.txt").read_text().startswith("key,")


# --- conformance --------------------------------------------------------------------------------
ENGINE = REPO / "examples" / "conformance" / "reference_engine.py"


def _keep_cases(folder, names):
    """Cut the corpus at ``folder`` down to ``names`` (the external runs stay short)."""
    index = json.loads((folder / "corpus.json").read_text())
    assert set(names) <= set(index["cases"])
    index["cases"] = names
    (folder / "corpus.json").write_text(json.dumps(index))


def test_conformance_export_and_check(tmp_path, capsys, monkeypatch):
    corpus = tmp_path / "corpus"
    assert main(["conformance", "export", str(corpus), "--quick"]) == 0
    n = len(json.loads((corpus / "corpus.json").read_text())["cases"])
    assert capsys.readouterr().out == f"wrote {n} cases to {corpus}\n"
    assert [p.name for p in tmp_path.iterdir()] == ["corpus"]   # no partial folder left over
    # one case per variant with a three-way tie at the end, and a random field
    names = [f"{p}-{c}-{s}-{kind}" for p in ("free", "directed") for c in ("midpoint", "arrival")
             for s in (8, 16) for kind in ("integer-ties", "R12-H8-a0.5")]
    _keep_cases(corpus, names)
    assert main(["conformance", "check", str(corpus), "--command",
                 f"{sys.executable} {ENGINE}"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[-1] == f"{len(names)} of {len(names)} cases pass ({len(names)} with the cost " \
                      "bit for bit)"
    # the same engine ending on the other side of every tie is rejected, exit status 1
    assert main(["conformance", "check", str(corpus), "--command",
                 f"{sys.executable} {ENGINE} --other-side"]) == 1
    out = capsys.readouterr().out.splitlines()
    failed = [ln for ln in out if ln.startswith("FAIL ")]
    assert failed and all("expected" in ln for ln in failed)
    assert out[-1].startswith(f"{len(names) - len(failed)} of {len(names)} cases pass")
    # exporting again replaces the corpus as a whole (here by one of two cases)
    from shearzone_graph import conformance

    cases = conformance.corpus_cases
    monkeypatch.setattr(conformance, "corpus_cases", lambda **kw: list(cases(**kw))[:2])
    assert main(["conformance", "-q", "export", str(corpus), "--quick", "-q"]) == 0
    assert capsys.readouterr().out == ""
    assert len(json.loads((corpus / "corpus.json").read_text())["cases"]) == 2
    kept = [name for name, _, _ in cases(quick=True)][:2]
    assert sorted(p.name for p in corpus.iterdir()) == sorted(["corpus.json", *kept])
    assert [p.name for p in tmp_path.iterdir()] == ["corpus"]


def test_conformance_bad_paths_and_values(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("keep\n")
    full = tmp_path / "full"
    full.mkdir()
    (full / "mine.txt").write_text("mine\n")
    engine = f"{sys.executable} {ENGINE}"
    from shearzone_graph.conformance import FORMAT
    for argv, words in [
            (["export", str(blocker / "c")], ("FOLDER", "a_file")),
            (["export", str(blocker)], ("FOLDER", "not a folder")),
            (["export", str(full)], ("FOLDER", "not empty", "no corpus")),
            (["check", str(tmp_path / "missing"), "--command", engine], ("FOLDER", "missing")),
            (["check", str(full), "--command", engine], ("FOLDER", "no corpus.json")),
            (["check", str(blocker), "--command", engine], ("FOLDER", "not a folder")),
            (["check", str(tmp_path), "--command", engine, "--timeout", "0"], ("--timeout", "0")),
            (["check", str(tmp_path), "--command", engine, "--timeout", "soon"],
             ("--timeout", "soon")),
            (["check", str(tmp_path), "--command", "no-such-engine-here"],
             ("--command", "no-such-engine-here")),
            (["check", str(tmp_path), "--command", ""], ("--command", "empty")),
            (["check", str(tmp_path), "--command", "'open"], ("--command", "quotation")),
            (["check", str(tmp_path)], ("--command",)),
            (["frobnicate"], ("frobnicate",)),
            ([], ("ACTION",))]:
        if argv[:1] == ["check"] and argv[1] == str(tmp_path):
            (tmp_path / "corpus.json").write_text(f'{{"format": {FORMAT}, "cases": []}}')
        rc = main(["conformance", *argv])
        _check_refused(rc, capsys.readouterr().err, *words)
    index = tmp_path / "corpus.json"
    for text, words in [('{"format": 99, "cases": []}', ("format 99",)),
                        ("[]", ("must hold a JSON object, got an array",)),
                        (f'{{"format": {FORMAT}, "version": "0.1.0"}}', ("'cases' is missing",)),
                        (f'{{"format": {FORMAT}, "version": "0.1.0", "cases": ["gone"], "files": {{}}}}',
                         ("gone (case 'gone')", "missing"))]:
        index.write_text(text)
        rc = main(["conformance", "check", str(tmp_path), "--command", engine])
        _check_refused(rc, capsys.readouterr().err, "FOLDER", str(tmp_path), *words)
    assert blocker.read_text() == "keep\n" and sorted(p.name for p in full.iterdir()) == \
        ["mine.txt"]


def test_the_conformance_flags_in_the_docs_are_the_commands_flags(capsys):
    """Every ``--flag`` on a ``shearzone conformance ACTION`` line of the docs is one of the
    action's options (a page once named a ``--full`` that export does not have)."""
    import re

    found = {}
    for page in ("cli.md", "conformance.md"):
        for m in re.finditer(r"shearzone conformance (export|check)\b([^\n`]*)",
                             (REPO / "docs" / page).read_text()):
            found.setdefault(m.group(1), set()).update(re.findall(r"--[a-z][a-z-]*", m.group(2)))
    assert found["export"] == {"--quick"} and {"--command", "--timeout"} <= found["check"]
    for action, flags in found.items():
        assert main(["conformance", action, "--help"]) == 0
        text = capsys.readouterr().out
        for flag in flags:
            assert re.search(rf"(^|[ ,]){flag}\b", text, re.M), (action, flag)


def test_the_package_metadata_uses_an_spdx_licence():
    """setuptools >= 77 reads ``license`` as an SPDX expression; the old table form prints a
    deprecation warning on every install."""
    import tomllib

    meta = tomllib.loads((REPO / "pyproject.toml").read_text())
    assert isinstance(meta["project"]["license"], str)
    assert "setuptools>=77" in meta["build-system"]["requires"]
    assert not any(c.startswith("License ::") for c in meta["project"].get("classifiers", []))


# --- the docs ------------------------------------------------------------------------------------
def _fence_problems(text: str) -> list[str]:
    """Closing code fences with text on them, and fences left open (markdown then runs the rest
    of the page into the code block)."""
    problems, opened = [], None
    for i, line in enumerate(text.splitlines(), 1):
        t = line.strip()
        if not t.startswith("```"):
            continue
        if opened is None:
            opened = i
        else:
            if t != "```":
                problems.append(f"line {i}: text on the closing fence of line {opened}: {t!r}")
            opened = None
    if opened is not None:
        problems.append(f"line {opened}: the fence is never closed")
    return problems


def test_code_fences_close_on_a_bare_line():
    assert _fence_problems("```text\na\n```\n") == []
    assert _fence_problems("```text\na\n``` b\n") and _fence_problems("```text\na\n")
    pages = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
    problems = [f"{p.relative_to(REPO)}: {x}" for p in pages for x in _fence_problems(p.read_text())]
    assert problems == []


def _make_cli():
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_cli", REPO / "docs" / "make_cli.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["make_cli"] = mod     # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


make_cli = _make_cli()


@pytest.fixture(scope="module")
def doc_session(tmp_path_factory, transition):
    """The examples of docs/cli.md and README.md, run in page order in one scratch folder."""
    return make_cli.Session(tmp_path_factory.mktemp("docs"))


def test_doc_timings_are_all_that_is_masked():
    line = "run      3000 bands, burn-in 128 (stationary), 880 bands/s, 3.4 s; engine scipy"
    assert make_cli.masked(line) == \
        "run      3000 bands, burn-in 128 (stationary), # bands/s, # s; engine scipy"
    for same in ("R_c = 49.91 +- 0.13   W = 4.82 +- 0.12", "(H/R_s = 0.5)", "holds 10 runs",
                 "2 worker(s)", "seed 2007", "R_s = 60, H = 30"):
        assert make_cli.masked(same) == same
    assert make_cli.masked("done 10, skipped 0, failed 0 in 26.9 s;") == \
        "done 10, skipped 0, failed 0 in # s;"


def test_every_shell_example_of_the_docs_is_run():
    names = [b.name for b in make_cli.all_blocks()]
    commands = [e.command for b in make_cli.all_blocks() for e in b.examples]
    assert any(n.startswith("README.md:") for n in names)
    for cmd in ("shearzone run --out out/default", "shearzone sweep fig2.toml --jobs 2",
                "shearzone export results/fig2.sqlite -o fig2.csv", "cat rs30.json"):
        assert cmd in commands, cmd
    assert any(c.startswith("shearzone continuum") for c in commands)


@pytest.mark.parametrize("name", [b.name for b in make_cli.all_blocks()])
def test_doc_example_prints_what_is_pasted(doc_session, name):
    """docs/cli.md and README.md show what the commands print now (`python docs/make_cli.py`
    pastes it); only timings may differ, and full-precision numbers to the cross-CPU
    contract of docs/reproducibility.md."""
    block = next(b for b in doc_session.order if b.name == name)
    for example, got in zip(block.examples, doc_session.outputs(name)):
        why = make_cli.difference(got, example.output)
        assert why is None, f"{example.page}:{example.line}: $ {example.command}: {why}\n{got}"


def test_after_an_interrupt_finalisers_are_quiet(monkeypatch):
    """Once the interrupt has had its line, what a half-done import's finaliser raises while
    the interpreter winds down (llvmlite's ObjectRef.__del__, seen at a Ctrl-C during numba's
    import) is not printed; before that, it is passed on as usual."""
    import types

    from shearzone_graph import cli
    from shearzone_graph.cli import _exit

    seen = []
    hook = _exit.unraisable(seen.append)
    oops = types.SimpleNamespace(exc_value=AttributeError("_as_parameter_"))
    monkeypatch.setattr(_exit, "stopping", False)
    monkeypatch.setattr(_exit, "interrupt_status", None)
    hook(oops)
    assert seen == [oops]

    def interrupted():
        raise KeyboardInterrupt

    assert cli.guarded("shearzone run", interrupted) == 130
    assert _exit.stopping
    hook(oops)
    assert seen == [oops]


def test_an_interrupted_command_leaves_with_128_plus_the_signal(monkeypatch):
    """The console script's last exit handler: after an interrupt it leaves with 130 (or 143)
    itself, before the interpreter's teardown, which may kill the process with SIGINT
    (status -2) when the interrupt passed through C code during an import."""
    from shearzone_graph import cli
    from shearzone_graph.cli import _exit, tools

    left = []
    monkeypatch.setattr(_exit.os, "_exit", left.append)
    monkeypatch.setattr(_exit, "interrupt_status", None)
    monkeypatch.setattr(_exit, "stopping", False)
    _exit.leave_after_interrupt()
    assert left == []

    def stopped():
        raise _exit.Interrupted(15)

    assert cli.guarded("shearzone sweep", stopped) == 143
    _exit.leave_after_interrupt()
    assert left == [143]
    # main() called from Python: the caller carries on, so nothing is left set
    monkeypatch.setitem(tools.PASSTHROUGH, "validate", lambda args: stopped())
    assert cli.main(["validate"]) == 143
    assert not _exit.stopping and _exit.interrupt_status is None


# --- read-only folders -------------------------------------------------------------------------
@pytest.fixture
def readonly_dir(tmp_path):
    """A folder nothing can be written into, for root too (a read-only tmpfs)."""
    where = tmp_path / "ro"
    where.mkdir()
    if os.geteuid() != 0:
        where.chmod(0o500)
        yield where
        where.chmod(0o700)
        return
    ok = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=64k", "tmpfs", str(where)],
                        capture_output=True).returncode == 0
    if not ok:
        pytest.skip("needs a read-only folder: this user is root (chmod does not stop root) and "
                    "cannot mount a read-only tmpfs; run as a normal user, or as root with mount")
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False)


def test_a_read_only_output_folder_is_refused_before_any_work(readonly_dir, capfd):
    """Every subcommand that writes: one line naming the flag and the folder, status 2,
    nothing written (the issue: validate and bench failed with OSError after computing)."""
    ro = str(readonly_dir)
    for argv, flag in [(["run", *SMALL, "--out", ro], "--out"),
                       (["run", *SMALL, "--out", f"{ro}/sub"], "--out"),
                       (["run", *SMALL, "--out", f"{ro}/../o", "--json", f"{ro}/n.json"], "--json"),
                       (["continuum", "--out", f"{ro}/c.csv", "--num", "2"], "--out"),
                       (["conformance", "export", f"{ro}/corpus", "--quick"], "FOLDER"),
                       (["validate", "run", "fig1", "--form", "quick", "--out", ro], "--out"),
                       (["bench", "--quick", "--out", ro], "--out")]:
        rc = main(argv)
        _check_refused(rc, capfd.readouterr().err, flag, ro)
    assert list(readonly_dir.iterdir()) == []


# --- outputs that would overwrite another output ---------------------------------------------
def test_an_output_path_that_is_another_output_or_another_kind_of_file_is_refused(tmp_path,
                                                                                  capsys):
    """``--json o/result.json`` replaced the full record with the headline numbers; ``--json``
    could also destroy the run's checkpoint or a result store, and ``export -o`` the store it
    reads. Each is refused before any work, naming the flag and the path, and nothing changes."""
    import hashlib

    store = tmp_path / "s.sqlite"
    grid = tmp_path / "g.toml"
    grid.write_text("[sweep]\nR_s = [6]\nH = 3\nbands = 20\n")
    assert main(["sweep", str(grid), "--store", str(store), "-q"]) == 0
    ck = tmp_path / "ck.npz"
    assert main(["run", *SMALL, "--replicas", "1", "--out", str(tmp_path / "c"),
                 "--checkpoint", str(ck), "-q", "--no-figure"]) == 0
    out = tmp_path / "o"
    out.mkdir()
    (out / "result.json").write_text('{"earlier": true}\n')
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    digest = lambda: {p.name: hashlib.sha256(p.read_bytes()).hexdigest()  # noqa: E731
                      for p in (store, ck, out / "result.json")}
    before = digest()
    o = ["--out", str(out)]
    for argv, words in [
            (["run", *SMALL, *o, "--json", str(out / "result.json")], ("--json", "result.json",
                                                                       "--out")),
            (["run", *SMALL, "--replicas", "2", *o, "--json",
              str(out / "replica_1" / "field.csv")],
             ("--json", "replica 1")),
            (["run", *SMALL, *o, "--json", str(store)], ("--json", "SQLite")),
            (["run", *SMALL, *o, "--json", str(ck)], ("--json", "zip")),
            (["run", *SMALL, *o, "--json", str(fifo)], ("--json", "not a regular file")),
            (["run", *SMALL, "--replicas", "1", *o, "--checkpoint", str(tmp_path / "k.npz"),
              "--json", str(tmp_path / "k.npz")], ("--json", "--checkpoint")),
            (["run", *SMALL, "--replicas", "1", *o, "--checkpoint", str(store)],
             ("--checkpoint", "SQLite")),
            (["run", *SMALL, "--replicas", "1", *o, "--checkpoint", str(out / "result.json")],
             ("--checkpoint", "result.json")),
            (["export", str(store), "-o", str(out / "result.json"), "--format", "csv"],
             ("--out", "JSON")),
            (["continuum", "--out", str(ck.with_suffix(".csv")), "--num", "1"], ()),
    ]:
        if argv[0] == "continuum":       # a CSV path that holds a store (renamed)
            ck.with_suffix(".csv").write_bytes(store.read_bytes())
            words = ("--out", "SQLite")
        rc = main(argv)
        _check_refused(rc, capsys.readouterr().err, *words)
    assert digest() == before
    assert sorted(p.name for p in out.iterdir()) == ["result.json"]
    # the same command's own kind of file is rewritten as before
    assert main(["run", *SMALL, *o, "--json", str(tmp_path / "h.json"), "-q",
                 "--no-figure"]) == 0
    assert main(["run", *SMALL, *o, "--json", str(tmp_path / "h.json"), "-q",
                 "--no-figure"]) == 0


def test_a_long_run_is_announced_whatever_its_size(tmp_path, capsys, monkeypatch):
    """A small lattice with a slow engine: its own first bands predict minutes, so the estimate
    is printed, however few its site-bands (this engine is slow for its first 45 bands only,
    so the run itself is short)."""
    from shearzone_graph.engines import register_engine, registry
    from shearzone_graph.engines.scipy_engine import ScipyEngine

    class Sleepy(ScipyEngine):
        name = "sleepy"
        calls = 0

        def compute(self, graph):
            type(self).calls += 1
            if type(self).calls <= 45:
                time.sleep(0.05)
            return super().compute(graph)

    monkeypatch.setattr(registry, "_REGISTRY", dict(registry._REGISTRY))
    register_engine("sleepy", Sleepy)
    run = ["run", "--split-radius", "6", "--bands", "1500", "--replicas", "1", "--engine",
           "sleepy", "--no-figure", "--out", str(tmp_path / "o")]
    assert Scene(split_radius=6, fill_height=3).n_sites * 1500 < 1e6     # far below 3e9
    assert main(run) == 0
    err = capsys.readouterr().err
    assert err.startswith("estimate about ") and " min, " in err, err   # ~ 1500 x 50 ms
    # a short run on a fast engine costs a few bands of timing and says nothing
    assert main(["run", *SMALL, "--out", str(tmp_path / "s"), "--no-figure"]) == 0
    assert "estimate" not in capsys.readouterr().err


def test_a_run_of_days_is_refused_unless_asked_and_a_long_one_is_announced(tmp_path, capsys,
                                                                           monkeypatch):
    """``run --bands 10**12`` computed until it was killed: beyond MAX_BANDS the number is
    refused; beyond budget.LIMIT_HOURS (measured on the run's first bands) the run is refused
    unless --long; beyond budget.SAY_SECONDS the estimate is printed first."""
    from shearzone_graph import budget

    rc = main(["run", "--split-radius", "10", "--bands", str(10**12), "--out",
               str(tmp_path / "a")])
    _check_refused(rc, capsys.readouterr().err, "bands", str(10**12))
    rc = main(["run", "--split-radius", "10", "--bands", str(10**9), "--out",
               str(tmp_path / "b")])
    _check_refused(rc, capsys.readouterr().err, "--bands", "more than 24 h", "--long")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
    # a short run with the limits lowered: announced, refused, and run with --long
    monkeypatch.setattr(budget, "SAY_SECONDS", 0.0)
    assert main([*(["run"] + SMALL), "--out", str(tmp_path / "c"), "-q", "--no-figure"]) == 0
    assert capsys.readouterr().err == ""           # -q: no estimate
    assert main(["run", *SMALL, "--out", str(tmp_path / "c"), "--no-figure"]) == 0
    err = capsys.readouterr().err
    assert err.startswith("estimate about ") and "measured on" in err
    monkeypatch.setattr(budget, "LIMIT_HOURS", 1e-9)
    rc = main(["run", *SMALL, "--out", str(tmp_path / "d"), "--no-figure"])
    _check_refused(rc, capsys.readouterr().err, "--bands", "--long")
    assert main(["run", *SMALL, "--out", str(tmp_path / "d"), "--no-figure", "--long",
                 "-q"]) == 0
    # the probe's bands are the run's own: the result is the run without a probe
    a = json.loads((tmp_path / "c" / "result.json").read_text())
    b = json.loads((tmp_path / "d" / "result.json").read_text())
    assert a["costs"] == b["costs"] and a["surface"] == b["surface"]
