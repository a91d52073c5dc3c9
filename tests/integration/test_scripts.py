"""A physicist's first script: replicas on two cores, with and without the main guard.

Without ``if __name__ == "__main__":`` the fork server's workers import the script again,
and its top-level call to ``run_replicas`` starts workers inside a worker: multiprocessing
stopped that with three tracebacks and ``BrokenProcessPool``. Now such a call runs its jobs
in the script's own process, with one warning that shows the guard.
"""

from __future__ import annotations

import ast
import os
import subprocess
import sys
from pathlib import Path

import pytest

from shearzone_graph.executor import _is_main_test

REPO = Path(__file__).resolve().parents[2]
BODY = ("comb, reps = run_replicas(scene, bands=120, replicas=3, rng=1, jobs=2)\n"
        "print(repr(comb['R_c']), [r.seed['spawn_key'] for r in reps])\n")
HEAD = "from shearzone_graph import Scene, run_replicas\nscene = Scene(split_radius=8, fill_height=4)\n"


def _run(tmp_path, name, text):
    script = tmp_path / name
    script.write_text(text)
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300,
                          env={**os.environ, "PYTHONPATH": str(REPO)})


def test_a_script_without_a_main_guard_runs_serially_with_one_warning(tmp_path):
    plain = _run(tmp_path, "plain.py", HEAD + BODY)
    guarded = _run(tmp_path, "guarded.py", HEAD + 'if __name__ == "__main__":\n' + "".join(
        "    " + ln + "\n" for ln in BODY.splitlines()))
    assert plain.returncode == 0 and guarded.returncode == 0, plain.stderr + guarded.stderr
    assert "Traceback" not in plain.stderr and "BrokenProcessPool" not in plain.stderr
    assert plain.stderr.count("RuntimeWarning") == 1
    assert "plain.py:3: RuntimeWarning" in plain.stderr
    assert 'if __name__ == "__main__":' in plain.stderr
    assert guarded.stderr == ""
    assert plain.stdout == guarded.stdout                # the same replicas, the same numbers


@pytest.mark.parametrize("test, guard", [('__name__ == "__main__"', True),
                                         ("'__main__' == __name__", True),
                                         ('__name__ != "__main__"', False),
                                         ('x == "__main__"', False),
                                         ("__name__ == 'mod'", False)])
def test_the_guard_is_recognised_in_either_spelling(test, guard):
    assert _is_main_test(ast.parse(test, mode="eval").body) is guard
