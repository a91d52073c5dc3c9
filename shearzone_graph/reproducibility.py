"""The reproducibility contract, as code: what agrees between two runs, and how closely.

docs/reproducibility.md states the contract; this module is its executable form, used by the
tests that hold the pasted outputs of the docs and by anyone comparing results from two
machines.

* **One machine, one environment**: a run is bit-identical to its rerun (timings aside).
* **Across CPUs** (the same versions of the package and its dependencies): everything the
  band dynamics produces is identical bit for bit (bands, costs, ends, the omega and
  occurrence fields, burn-in) and so are the fitted zones and their errors, whose arithmetic
  uses no CPU-dependent kernel (``fits._dot``). The statistics of the series
  (:data:`STATISTICS`: ``tau_int``, ``n_eff``, the drift ``z``, ``error_tau``) go through
  the FFT, LAPACK
  and numpy's vectorised logarithm, whose code is chosen by the CPU at run time; they agree
  to :data:`RTOL` relative (measured: within 2e-13).
* **Printed output**: a number printed with at least :data:`FULL_DIGITS` significant digits
  agrees to :data:`RTOL`; every other character is identical.

:func:`baseline_cpu_env` gives the environment that forces every run-time CPU dispatch down
to its baseline (numpy, OpenBLAS, numba, the C library), to test this on one machine.

Examples
--------
>>> printout_difference('"R_c": 24.86731961661108,', '"R_c": 24.86731961660509,')
>>> printout_difference("R_c = 49.93", "R_c = 49.94")
"number 1: '49.93' printed, '49.94' pasted (printed at 4 digits: must be identical)"
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping

__all__ = ["RTOL", "FULL_DIGITS", "STATISTICS", "TIMINGS", "result_differences",
           "printout_difference", "baseline_cpu_env"]

#: Relative agreement promised across CPUs for the numbers that may differ at all.
RTOL = 1e-9

#: A printed number with this many significant digits or more is compared to :data:`RTOL`.
FULL_DIGITS = 10

#: Result keys (at any depth) whose values are statistics of the series: within RTOL. A key
#: ``tau_int_cost`` (the summary's flat form) counts as ``tau_int``.
STATISTICS = frozenset({"tau_int", "n_eff", "z", "error_tau"})


def _is_statistic(key) -> bool:
    return isinstance(key, str) and (key in STATISTICS
                                     or any(key.startswith(f"{s}_") for s in STATISTICS))

#: Result keys (at any depth) that are measurements of the machine, not of the model.
TIMINGS = frozenset({"timings", "wall_seconds", "bands_per_second"})

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")


def _close(a: float, b: float, rtol: float) -> bool:
    if math.isnan(a) and math.isnan(b):
        return True
    return a == b or abs(a - b) <= rtol * max(abs(a), abs(b), 1.0)


def result_differences(a, b, rtol: float = RTOL, _path: str = "", _loose: bool = False
                       ) -> list[str]:
    """Where two results (``SimulationResult.to_dict()`` or a ``result.json``) break the contract.

    Parameters
    ----------
    a, b : dict
        The two results (nested dicts, lists and scalars).
    rtol : float
        The relative agreement allowed for :data:`STATISTICS`.

    Returns
    -------
    list of str
        One line per difference, naming its path (``/stationarity/cost/z``); empty when the
        two agree: every value identical, :data:`STATISTICS` within ``rtol`` (a NaN equals a
        NaN), :data:`TIMINGS` not compared.

    Examples
    --------
    >>> result_differences({"R_c": 1.0, "tau_int": {"cost": 2.0}, "wall_seconds": 3.0},
    ...                    {"R_c": 1.0, "tau_int": {"cost": 2.0 + 1e-13}, "wall_seconds": 4.0})
    []
    >>> result_differences({"R_c": 1.0}, {"R_c": 1.0 + 1e-13})
    ['/R_c: 1.0 against 1.0000000000001 (must be identical)']
    """
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        out = []
        for k in sorted(set(a) | set(b), key=str):
            if k in TIMINGS:
                continue
            if k not in a or k not in b:
                out.append(f"{_path}/{k}: only in {'the first' if k in a else 'the second'}")
                continue
            out += result_differences(a[k], b[k], rtol, f"{_path}/{k}", _loose or _is_statistic(k))
        return out
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{_path}: {len(a)} items against {len(b)}"]
        out = []
        for i, (x, y) in enumerate(zip(a, b)):
            out += result_differences(x, y, rtol, f"{_path}[{i}]", _loose)
        return out
    if isinstance(a, float) and isinstance(b, float):
        same = _close(a, b, rtol) if _loose else (a == b or (math.isnan(a) and math.isnan(b)))
        if same:
            return []
        return [f"{_path}: {a!r} against {b!r} "
                f"({'beyond rtol ' + format(rtol, 'g') if _loose else 'must be identical'})"]
    if type(a) is not type(b) or a != b:
        return [f"{_path}: {a!r} against {b!r}"]
    return []


def _digits(token: str) -> int:
    mantissa = re.split(r"[eE]", token)[0].lstrip("+-").replace(".", "")
    return len(mantissa.lstrip("0")) or 1


def printout_difference(got: str, pasted: str, rtol: float = RTOL) -> str | None:
    """``None`` if ``got`` is what ``pasted`` shows under the contract, else the first difference.

    The text between numbers must be identical. A number pasted with :data:`FULL_DIGITS` or
    more significant digits (a float printed in full) agrees when within ``rtol``; a number
    printed rounded must be identical.
    """
    words_got, words_pasted = _NUMBER.split(got), _NUMBER.split(pasted)
    nums_got, nums_pasted = _NUMBER.findall(got), _NUMBER.findall(pasted)
    if words_got != words_pasted or len(nums_got) != len(nums_pasted):
        for i, (x, y) in enumerate(zip(got.splitlines(), pasted.splitlines()), 1):
            if _NUMBER.sub("#", x) != _NUMBER.sub("#", y):
                return f"line {i}: {x!r} printed, {y!r} pasted"
        return (f"{len(got.splitlines())} lines printed, {len(pasted.splitlines())} pasted")
    for i, (x, y) in enumerate(zip(nums_got, nums_pasted), 1):
        if x == y:
            continue
        n = _digits(y)
        if n >= FULL_DIGITS and _close(float(x), float(y), rtol):
            continue
        rule = (f"beyond rtol {rtol:g}" if n >= FULL_DIGITS
                else f"printed at {n} digits: must be identical")
        return f"number {i}: {x!r} printed, {y!r} pasted ({rule})"
    return None


def baseline_cpu_env() -> dict[str, str]:
    """Environment variables that force every run-time CPU dispatch down to its baseline.

    * numpy: ``NPY_DISABLE_CPU_FEATURES`` lists every dispatch target this CPU has beyond
      numpy's baseline (``X86_V3`` ... on x86-64);
    * OpenBLAS: ``OPENBLAS_CORETYPE`` picks its generic kernel (``Prescott`` on x86-64,
      ``ARMV8`` on arm64);
    * numba: ``NUMBA_CPU_NAME=generic`` compiles for no particular CPU;
    * glibc: ``GLIBC_TUNABLES`` hides AVX, AVX2 and FMA from its function selection
      (``exp``, ``log``, ``memcpy`` ...), on x86-64.

    Set them in a *new* process: each library reads them when it loads.
    """
    import platform

    import numpy as np

    found = list(np.show_config(mode="dicts")["SIMD Extensions"].get("found", []))
    env = {"NUMBA_CPU_NAME": "generic"}
    if found:
        env["NPY_DISABLE_CPU_FEATURES"] = " ".join(found)
    machine = platform.machine().lower()
    if machine in ("x86_64", "amd64"):
        env["OPENBLAS_CORETYPE"] = "Prescott"
        env["GLIBC_TUNABLES"] = "glibc.cpu.hwcaps=-AVX,-AVX2,-FMA,-AVX512F"
    elif machine in ("aarch64", "arm64"):
        env["OPENBLAS_CORETYPE"] = "ARMV8"
    return env


def main(argv=None) -> int:
    """Print :func:`baseline_cpu_env` as shell ``export`` lines (``eval "$(python -m ...)"``)."""
    import argparse
    import shlex

    argparse.ArgumentParser(
        prog="python -m shearzone_graph.reproducibility",
        description="Print the environment that forces every run-time CPU dispatch down to "
                    "its baseline, as shell export lines: eval \"$(python -m "
                    "shearzone_graph.reproducibility)\"").parse_args(argv)
    for k, v in baseline_cpu_env().items():
        print(f"export {k}={shlex.quote(v)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
