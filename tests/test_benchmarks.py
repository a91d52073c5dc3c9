"""Smoke runs of the benchmarks (their numbers are not tested: speed is measured, not asserted)."""

import json
import subprocess
import sys
from pathlib import Path


def test_bench_quick_writes_json(tmp_path):
    from shearzone_graph.bench import main

    main(["--quick", "--out", str(tmp_path)])
    d = json.loads((tmp_path / "bench_engines.json").read_text())
    assert d["rows"] and d["ratios"] and d["summary"]["targets"]
    # every faster engine's cost equals the oracle's on the benchmark scenes
    for r in d["rows"]:
        if "rel_cost" in r:
            assert r["rel_cost"] < 1e-12, r


def test_accuracy_quick(tmp_path):
    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, str(root / "benchmarks" / "accuracy.py"), "--quick",
                    "--out", str(tmp_path)], check=True, capture_output=True)
    d = json.loads((tmp_path / "accuracy.json").read_text())
    assert d["recommendation"] and (tmp_path / "accuracy.png").stat().st_size > 1000
