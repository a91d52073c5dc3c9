"""Smoke runs of the benchmarks (their numbers are not tested: speed is measured, not asserted)."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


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


def test_scale_and_run_smoke(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "scale", "--sizes", "20", "30",
                           "--paths", "directed", "--engines", "dag-numba", "scipy", "--bands",
                           "2", "--out", str(tmp_path)], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    d = json.loads((tmp_path / "bench_scale.json").read_text())
    assert len(d["rows"]) == 4 and all(r["peak_MiB"] > 0 and r["estimate_MiB"] > 0
                                       for r in d["rows"])
    proc = subprocess.run([sys.executable, "-m", "benchmarks", "run", "--split-radius", "12",
                           "--fill-height", "8", "--bands", "40", "--out", str(tmp_path)],
                          cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    d = json.loads((tmp_path / "bench_run.json").read_text())
    assert d["bands"] == 40 and d["total_s"] > 0 and "R_c" in d["summary"]


def test_accuracy_quick(tmp_path):
    subprocess.run([sys.executable, str(ROOT / "benchmarks" / "accuracy.py"), "--quick",
                    "--out", str(tmp_path)], check=True, capture_output=True)
    d = json.loads((tmp_path / "accuracy.json").read_text())
    assert d["recommendation"] and (tmp_path / "accuracy.png").stat().st_size > 1000
