"""Smoke runs of the benchmarks (their numbers are not tested: speed is measured, not asserted)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_bench_quick_writes_json_and_says_where_targets_are_defined(tmp_path, capsys):
    from benchmarks import main

    assert main(["--quick", "--out", str(tmp_path), "--markdown", str(tmp_path / "t.md")]) == 0
    out = capsys.readouterr().out
    assert "targets (defined at R_s = 600, H = 450)" in out and "NOT met" not in out
    assert "not assessed" in out and "load" in out
    d = json.loads((tmp_path / "bench_engines.json").read_text())
    assert d["machine"]["cpu"] and d["machine"]["cores"] >= 1 and d["machine"]["load_average"]
    assert {t["met"] for t in d["summary"]["targets"]} == {None}
    engines = {(r["engine"], r["paths"]) for r in d["results"]}
    assert ("incremental", "free") in engines and ("scipy", "directed") in engines
    for r in d["results"]:
        if "step" in r:     # the band step is the package's, checked against the oracle
            assert r["step"]["rel_cost_vs_oracle"] < 1e-12, r
            assert abs(sum(r["step"]["shares"].values()) - 1) < 1e-9
    assert "| target | measured | required | met |" in (tmp_path / "t.md").read_text()


def test_bench_does_not_copy_the_band_step():
    """The harness times Simulation.step; it never redraws strengths itself."""
    for f in (ROOT / "benchmarks").glob("*.py"):
        text = f.read_text()
        if f.name == "accuracy.py":
            continue
        for banned in ("graph.update(", "refresh_sites(", "from_xi(", ".notify("):
            assert banned not in text, (f.name, banned)


def test_scale_smoke(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "scale", "--sizes", "12", "20",
                           "--paths", "directed", "--engines", "dag-numba", "--bands",
                           "2", "--burn", "2", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    d = json.loads((tmp_path / "bench_scale.json").read_text())
    assert len(d["rows"]) == 2 and all(r["peak_MiB"] > 0 and r["estimate_MiB"] > 0
                                       for r in d["rows"])
    assert set(d["exponents"]["band_step_s"]) == {"dag-numba/directed"}


def test_run_smoke(tmp_path, capsys):
    from benchmarks import main

    assert main(["run", "--split-radius", "12", "--fill-height", "8", "--bands", "40",
                 "--engine", "scipy", "--out", str(tmp_path)]) == 0
    d = json.loads((tmp_path / "bench_run.json").read_text())
    assert d["bands"] == 40 and d["total_s"] > 0 and "R_c" in d["summary"]
    assert d["machine"]["load_average_end"]
    assert d["command"].startswith("python -m benchmarks run --split-radius 12 ")


def test_replicas_harness_pairs_the_timings(tmp_path, capsys, monkeypatch):
    """The harness logic (the real 2-job run is a benchmark: worker start-up takes seconds)."""
    from benchmarks import main
    from shearzone_graph import dynamics

    calls, real = [], dynamics.run_replicas

    def fake(scene, bands, replicas, engine, rng, jobs):
        calls.append(jobs)
        return {}, real(scene, bands=bands, replicas=replicas, engine=engine,
                                         rng=rng, jobs=1)[1]

    monkeypatch.setattr(dynamics, "run_replicas", fake)
    import benchmarks.replicas as rep

    assert rep.spin(1000) >= 0
    monkeypatch.setattr(rep, "control", lambda jobs, tasks: {"speedup": 1.5, "tasks": tasks})
    assert main(["replicas", "--split-radius", "8", "--fill-height", "4", "--bands", "20",
                 "--replicas", "2", "--pairs", "2", "--engine", "scipy",
                 "--out", str(tmp_path)]) == 0
    assert calls == [1, 2, 1, 2, 1, 2]        # warm-ups, then (1 job, 2 jobs) pairs
    d = json.loads((tmp_path / "bench_replicas.json").read_text())
    assert d["identical"] and len(d["paired_speedups"]) == 2 and d["cores_usable"] >= 1
    assert d["control"]["speedup"] == 1.5


def test_accuracy_quick(tmp_path, capsys):
    from benchmarks.accuracy import main

    main(["--quick", "--out", str(tmp_path)])
    d = json.loads((tmp_path / "accuracy.json").read_text())
    assert d["recommendation"] and (tmp_path / "accuracy.png").stat().st_size > 1000


# --- the tool's arguments: one line and status 2, checked before any work ------------------
def _refused(rc, err, *words):
    assert rc == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)


BAD = [
    (["--sizes", "-5"], ("--sizes", "-5")),
    (["--sizes", "0"], ("--sizes", "0")),
    (["--sizes", "ten"], ("--sizes", "ten")),
    (["--alpha", "2", "--sizes", "10"], ("--alpha", "2")),
    (["--alpha", "nan", "--sizes", "10"], ("--alpha", "nan")),
    (["--repeats", "0", "--sizes", "10"], ("--repeats", "0")),
    (["--bands", "0", "--sizes", "10"], ("--bands", "0")),
    (["--burn", "-1", "--sizes", "10"], ("--burn", "-1")),
    (["--sizes", "99999"], ("--sizes", "GiB")),                 # refused by sizing, not allocated
    (["--markdown", "t.txt", "--sizes", "10"], ("--markdown", ".md")),
    (["scale", "--sizes", "0"], ("bench scale", "--sizes")),
    (["scale", "--engines", "nope"], ("--engines", "nope")),
    (["scale", "--bands", "-1"], ("--bands", "-1")),
    (["run", "--bands", "0"], ("bench run", "--bands")),
    (["run", "--disorder", "1.5"], ("--disorder", "1.5")),
    (["run", "--split-radius", "0"], ("--split-radius", "0")),
    (["run", "--engine", "fastest"], ("--engine", "fastest")),
    (["replicas", "--jobs", "1"], ("bench replicas", "--jobs")),
    (["replicas", "--replicas", "0"], ("--replicas", "0")),
]


@pytest.mark.parametrize("argv, words", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_values_get_one_line_and_status_2(argv, words, capsys, monkeypatch):
    from benchmarks import main

    monkeypatch.setenv("SHEARZONE_PROG", "shearzone bench")
    rc = main(argv)
    cap = capsys.readouterr()
    _refused(rc, cap.err, "shearzone bench", *words)
    assert cap.out == ""          # nothing ran


@pytest.mark.parametrize("sub", [[], ["scale"], ["run"], ["replicas"]])
def test_unwritable_out_is_refused_before_any_work(sub, tmp_path, capsys):
    from benchmarks import main

    blocker = tmp_path / "a_file"
    blocker.write_text("keep\n")
    rc = main([*sub, "--out", str(blocker / "x")])
    cap = capsys.readouterr()
    _refused(rc, cap.err, "--out", "a_file")
    assert cap.out == "" and blocker.read_text() == "keep\n"


def test_shearzone_bench_usage_and_errors_say_what_the_user_typed():
    """Through the CLI (a subprocess in the checkout): usage lines and errors name
    'shearzone bench', one line, status 2, no traceback."""
    from shearzone_graph.cli import main as cli_main

    proc = subprocess.run([sys.executable, "-c", ("import sys; from shearzone_graph.cli import "
                           "main; sys.exit(main(sys.argv[1:]))"), "bench", "--sizes", "-5"],
                          cwd=ROOT, capture_output=True, text=True, check=False)
    _refused(proc.returncode, proc.stderr, "shearzone bench: error: argument --sizes")
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "scale", "--help"], cwd=ROOT,
                          capture_output=True, text=True, check=False,
                          env={**__import__("os").environ, "SHEARZONE_PROG": "shearzone bench"})
    assert proc.returncode == 0 and proc.stdout.startswith("usage: shearzone bench scale ")
    assert cli_main is not None


def test_progress_lines_go_to_a_terminal_only(tmp_path):
    """On a terminal, stderr gets progress lines; through a pipe it gets nothing."""
    import os
    import pty

    argv = [sys.executable, "-m", "benchmarks", "run", "--split-radius", "10",
            "--fill-height", "6", "--bands", "20", "--engine", "scipy"]
    master, slave = pty.openpty()
    try:
        proc = subprocess.run(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=slave, text=True, check=False,
                              timeout=120)
        os.close(slave)
        chunks = []
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:
                break
            if not data:
                break
            chunks.append(data)
    finally:
        os.close(master)
    err = b"".join(chunks).decode()
    assert proc.returncode == 0
    assert "python -m benchmarks run: 20 of 20 bands" in err, err
    piped = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=120, check=False)
    assert piped.returncode == 0 and piped.stderr == "" and "20 bands" in piped.stdout


def test_speed_page_is_generated_from_the_committed_data():
    """docs/speed.md is exactly what `python -m benchmarks doc` renders from
    docs/figures/speed/*.json: every number on the page is one of the data's."""
    from benchmarks.speeddoc import DATA, PAGE, render

    assert (DATA / "bench_engines.json").is_file()
    assert PAGE.read_text() == render(DATA), "docs/speed.md is stale: run python -m benchmarks doc"
    page = PAGE.read_text()
    d = json.loads((DATA / "bench_engines.json").read_text())
    for t in d["summary"]["targets"]:        # the targets as measured, on the page
        assert f"| {t['name']} |" in page and f"{t['value']:.2f}" in page


def test_doc_check_reports_a_stale_page(tmp_path, capsys):
    from benchmarks import main
    from benchmarks.speeddoc import DATA

    page = tmp_path / "speed.md"
    assert main(["doc", "--data", str(DATA), "--out", str(page)]) == 0
    assert main(["doc", "--data", str(DATA), "--out", str(page), "--check"]) == 0
    page.write_text(page.read_text().replace("| yes |", "| no |", 1))
    assert main(["doc", "--data", str(DATA), "--out", str(page), "--check"]) == 1
    assert main(["doc", "--data", str(tmp_path / "none")]) == 2
    assert "no bench_engines.json" in capsys.readouterr().err
