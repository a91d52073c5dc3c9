"""The comparison rules of the reproducibility contract (shearzone_graph.reproducibility)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shearzone_graph import fits
from shearzone_graph.reproducibility import (FULL_DIGITS, RTOL, baseline_cpu_env,
                                             printout_difference, result_differences)

RESULT = {"surface": {"position": 24.86731961661108, "width": 3.1777522507358924},
          "costs": [65931.60403547471, 68162.22288500486], "ends_r": [27, 20],
          "stationarity": {"cost": {"z": 0.13474761349440806, "tau_int": 1.7351853774416788,
                                    "reason": "ok"}},
          "tau_int": {"cost": 1.76, "open": None}, "n_eff": {"cost": 815.2},
          "summary": {"tau_int_open": 1.1932367149758454, "R_c": 24.86731961661108},
          "timings": {"solve": 1.0}, "wall_seconds": 2.0}


def _with(path, value):
    import copy

    r = copy.deepcopy(RESULT)
    *head, last = path
    d = r
    for k in head:
        d = d[k]
    d[last] = value
    return r


def test_a_result_agrees_with_itself_and_its_timings_are_not_compared():
    assert result_differences(RESULT, RESULT) == []
    assert result_differences(RESULT, _with(["timings", "solve"], 7.0)) == []
    assert result_differences(RESULT, _with(["wall_seconds"], 9.0)) == []


@pytest.mark.parametrize("path", [["surface", "position"], ["costs", 1], ["summary", "R_c"]])
def test_the_model_s_numbers_must_be_identical(path):
    d = RESULT
    for k in path:
        d = d[k]
    moved = _with(path, d * (1 + 1e-15))
    diffs = result_differences(RESULT, moved)
    assert len(diffs) == 1 and "must be identical" in diffs[0]


@pytest.mark.parametrize("path", [["stationarity", "cost", "z"], ["tau_int", "cost"],
                                  ["n_eff", "cost"], ["summary", "tau_int_open"]])
def test_statistics_of_the_series_agree_to_rtol(path):
    d = RESULT
    for k in path:
        d = d[k]
    assert result_differences(RESULT, _with(path, d * (1 + RTOL / 10))) == []
    far = result_differences(RESULT, _with(path, d * (1 + 10 * RTOL) + 10 * RTOL))
    assert len(far) == 1 and "beyond rtol" in far[0]


def test_structure_and_other_values_must_match():
    assert result_differences(RESULT, _with(["ends_r", 0], 28))
    assert result_differences(RESULT, _with(["stationarity", "cost", "reason"], "drift"))
    assert result_differences(RESULT, _with(["costs"], [1.0]))
    assert result_differences(RESULT, {k: v for k, v in RESULT.items() if k != "costs"})
    assert result_differences({"a": float("nan")}, {"a": float("nan")}) == []


def test_printouts_compare_full_precision_numbers_to_rtol_and_the_rest_exactly():
    pasted = '"R_c": 24.86731961661108,\n"W": 3.18 +- 0.08 (4 replicas)\n'
    # another CPU's last digits (the value an AMD EPYC printed with OpenBLAS's own kernel)
    assert printout_difference('"R_c": 24.86731961660509,\n"W": 3.18 +- 0.08 (4 replicas)\n',
                               pasted) is None
    assert "beyond rtol" in printout_difference(
        '"R_c": 24.86731961,\n"W": 3.18 +- 0.08 (4 replicas)\n'.replace("24.86731961",
                                                                         "24.86741961661108"),
        pasted)
    assert "must be identical" in printout_difference(
        '"R_c": 24.86731961661108,\n"W": 3.19 +- 0.08 (4 replicas)\n', pasted)
    assert "line 2" in printout_difference(
        '"R_c": 24.86731961661108,\n"W": 3.18 +- 0.08 (4 runs)\n', pasted)
    assert printout_difference(pasted + "extra\n", pasted) is not None
    assert printout_difference("n = 1234567890123", "n = 1234567890124") is None
    assert printout_difference("n = 123456789", "n = 123456788") is not None
    assert FULL_DIGITS == 10


def test_the_fit_sums_are_correctly_rounded_whatever_the_order():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=999) * 1e3, rng.normal(size=999)
    want = math.fsum((a * b).tolist())
    perm = rng.permutation(999)
    assert fits._dot(a, b) == want == fits._dot(a[perm], b[perm])
    z = np.linspace(-6, 6, 101)
    assert np.array_equal(fits._gauss(z), np.array([math.exp(-v * v) for v in z]))


def test_the_baseline_environment_names_every_dispatch_this_cpu_has():
    env = baseline_cpu_env()
    assert env["NUMBA_CPU_NAME"] == "generic"
    found = np.show_config(mode="dicts")["SIMD Extensions"].get("found", [])
    assert env.get("NPY_DISABLE_CPU_FEATURES", "").split() == found
