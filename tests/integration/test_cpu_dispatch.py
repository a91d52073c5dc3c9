"""The reproducibility contract of docs/reproducibility.md, across CPU features.

The same runs are made in two fresh processes, one as this machine runs them and one with
every run-time CPU dispatch forced down to its baseline
(:func:`shearzone_graph.reproducibility.baseline_cpu_env`: numpy's SIMD targets, OpenBLAS's
kernel, numba's target CPU, the C library's function selection). The results must agree by
the contract: the band dynamics and the fitted zones bit for bit, the statistics of the
series to ``RTOL``. On an AMD EPYC, forcing OpenBLAS's generic kernel alone moved a fitted
``R_c`` in its 12th digit before the fit summed without BLAS.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from shearzone_graph.reproducibility import baseline_cpu_env, result_differences

REPO = Path(__file__).resolve().parents[2]

# Runs in the child: a single run on each engine family (the oracle, the compiled
# incremental engine, the compiled DAG sweep on directed paths), replicas combined, and
# what the process's libraries report of the CPU they target.
CHILD = r"""
import json, sys
import numba
import numpy as np
from shearzone_graph import Scene, available_engines, run_replicas, simulate

free = Scene(split_radius=14, fill_height=9, disorder=0.5)
directed = Scene(split_radius=14, fill_height=9, disorder=0.3, paths="directed")
engines = available_engines()
simd = np.show_config(mode="dicts")["SIMD Extensions"]
out = {"runs": {}, "cpu": {"numpy": simd.get("found", []), "numba": numba.config.CPU_NAME}}
for name, scene, engine in [("scipy", free, "scipy"), ("incremental", free, "incremental"),
                            ("dag-numba", directed, "dag-numba")]:
    if engine in engines:
        out["runs"][name] = simulate(scene, bands=300, engine=engine, rng=5,
                                     progress=False).to_dict()
combined, reps = run_replicas(free, bands=200, replicas=2, rng=9, jobs=1)
out["runs"]["replicas"] = {"combined": combined, "replicas": [r.to_dict() for r in reps]}
json.dump(out, sys.stdout)
"""


def _child(env_extra: dict[str, str]) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO), **env_extra}
    return subprocess.Popen([sys.executable, "-c", CHILD], cwd=REPO, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_runs_agree_with_every_cpu_dispatch_forced_to_its_baseline():
    forced = baseline_cpu_env()
    procs = [_child({}), _child(forced)]          # both at once: the baseline one compiles
    outs = []
    for p in procs:
        stdout, stderr = p.communicate(timeout=600)
        assert p.returncode == 0, stderr[-3000:]
        outs.append(json.loads(stdout))
    here, base = outs
    # the forcing took effect where it can be seen from Python
    assert base["cpu"]["numba"] == "generic"
    assert base["cpu"]["numpy"] == []
    assert set(here["runs"]) == set(base["runs"]) and "scipy" in here["runs"]
    diffs = result_differences(here["runs"], base["runs"])
    assert diffs == [], f"{len(diffs)} differences, first: {diffs[:10]}"
