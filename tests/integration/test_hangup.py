"""A closed terminal is an interrupt, a signal at start-up is one line, and an ignored signal
stays ignored.

* SIGHUP is handled as SIGTERM: a run writes its checkpoint and says so in one line (status
  129), a sweep stops its workers and leaves no process behind; under ``nohup`` (SIGHUP
  ignored) the command carries on.
* A signal that lands in the command's imports (generated here: a ``sitecustomize`` on the
  path sends it when a chosen module is first looked up) waits until the command can answer:
  one line, 128 + the signal, never a traceback.
* Started with SIGINT ignored (``nohup``, ``&``), the command ignores Ctrl-C as such jobs do,
  and the signal tests pass.

Each command here runs in a session of its own with SIGINT back to its default (the test
process itself may have been started with it ignored).
"""

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import psutil  # a test dependency (the test extra): its absence fails, never skips

import shearzone_graph
from shearzone_graph.cli import READY_ENV

REPO = Path(shearzone_graph.__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
CLI = [sys.executable, "-m", "shearzone_graph.cli"]
LONG_GRID = "[sweep]\nR_s = [10, 12, 14, 16]\nH = [4, 6]\nalpha = 0.5\nbands = 100000\nseed = 3\n"


def _dispositions(ignore=()):
    """preexec_fn: SIGINT and SIGHUP at their defaults, then the signals of ``ignore``
    ignored (as ``nohup`` and ``&`` leave them)."""
    def preexec():
        for sig in (signal.SIGINT, signal.SIGHUP):
            signal.signal(sig, signal.SIG_DFL)
        for sig in ignore:
            signal.signal(sig, signal.SIG_IGN)
    return preexec


def start(cmd, tmp_path, name, ignore=(), env=None):
    out, err = tmp_path / f"{name}.out", tmp_path / f"{name}.err"
    ready = tmp_path / f"{name}.ready"
    with open(out, "w") as o, open(err, "w") as e:
        proc = subprocess.Popen(cmd, env={**(env or ENV), READY_ENV: str(ready)},
                                start_new_session=True, stdout=o, stderr=e, text=True,
                                cwd=tmp_path, preexec_fn=_dispositions(ignore))
    proc.err_path, proc.ready = err, ready
    return proc


def wait_for(cond, proc, what, timeout=60.0):
    deadline = time.monotonic() + timeout
    while not cond():
        assert proc.poll() is None, f"exited with {proc.returncode} before {what}: " \
                                    f"{proc.err_path.read_text()}"
        assert time.monotonic() < deadline, f"not {what} after {timeout} s"
        time.sleep(0.02)


def finish(proc, timeout=60):
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise AssertionError("the command did not stop") from None
    return proc.err_path.read_text()


def _run_cmd(ck, out, bands="100000"):
    return [*CLI, "run", "--split-radius", "12", "--fill-height", "6", "--bands", bands,
            "--seed", "5", "--checkpoint", str(ck), "--out", str(out), "--no-figure", "-v"]


def _into_the_bands(proc, bands="100000"):
    # -v says when the bands start (the first periodic save is after 60 s)
    wait_for(lambda: f"running {bands} bands" in proc.err_path.read_text(), proc,
             "into the bands")
    time.sleep(0.5)


def test_a_closed_terminal_checkpoints_a_run_and_says_so(tmp_path):
    """SIGHUP ended `run --checkpoint` silently with 129: no checkpoint, an empty --out left."""
    ck, out = tmp_path / "run.ckpt", tmp_path / "o"
    proc = start(_run_cmd(ck, out), tmp_path, "hup")
    _into_the_bands(proc)
    os.kill(proc.pid, signal.SIGHUP)
    err = finish(proc)
    assert proc.returncode == 128 + signal.SIGHUP, err
    last = err.splitlines()[-1]
    assert last.startswith(f"shearzone run: stopped by SIGHUP; checkpoint '{ck}' holds "), err
    assert re.search(r" bands?; the same command continues from there$", last), last
    assert "Traceback" not in err
    assert ck.exists() and not out.exists()


def _descendants(pid):
    try:
        return psutil.Process(pid).children(recursive=True)
    except psutil.NoSuchProcess:
        return []


def _alive(procs):
    alive = []
    for p in procs:
        try:
            if p.is_running() and p.status() != psutil.STATUS_ZOMBIE:
                alive.append(p)
        except psutil.NoSuchProcess:
            pass
    return alive


def test_a_closed_terminal_stops_a_sweep_and_leaves_no_process(tmp_path):
    """SIGHUP to the main process of `sweep --jobs 2` left the fork server, the resource
    tracker and both workers running."""
    (tmp_path / "long.toml").write_text(LONG_GRID)
    proc = start([*CLI, "sweep", "long.toml", "--store", "s.sqlite", "--jobs", "2"], tmp_path,
                 "sweep")

    def workers():   # the fork server's children
        kids = {p.pid for p in _descendants(proc.pid)
                if p.ppid() == proc.pid}
        return [p for p in _descendants(proc.pid) if p.ppid() in kids]

    wait_for(lambda: len(workers()) >= 2, proc, "running two workers")
    family = _descendants(proc.pid)
    os.kill(proc.pid, signal.SIGHUP)
    try:
        err = finish(proc)
        deadline = time.monotonic() + 5
        while _alive(family) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = _alive(family)
    finally:
        for p in _alive(family):
            p.kill()
    assert proc.returncode == 128 + signal.SIGHUP, err
    assert err == "shearzone sweep: stopped by SIGHUP\n", err
    assert not left, [" ".join(p.cmdline())[:80] for p in left]


def test_under_nohup_the_hangup_and_ctrl_c_are_ignored(tmp_path):
    """Started with SIGHUP and SIGINT ignored (nohup ... &), the run goes on through both:
    a Ctrl-C used to be recorded during the band loop and end the run early, with fewer
    bands and status 0. SIGTERM still stops it with its checkpoint."""
    ck, out = tmp_path / "run.ckpt", tmp_path / "o"
    proc = start(_run_cmd(ck, out), tmp_path, "nohup", ignore=(signal.SIGHUP, signal.SIGINT))
    _into_the_bands(proc)
    os.kill(proc.pid, signal.SIGHUP)
    os.kill(proc.pid, signal.SIGINT)
    time.sleep(1.0)
    assert proc.poll() is None, proc.err_path.read_text()
    os.kill(proc.pid, signal.SIGTERM)
    err = finish(proc)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert err.splitlines()[-1].startswith("shearzone run: stopped by SIGTERM; checkpoint "), err


SITECUSTOMIZE = '''
import os, signal, sys

class _SignalAtImport:
    """Sends a signal to this process when the module INTERRUPT_AT is first looked up."""
    sent = False

    def find_spec(self, name, path=None, target=None):
        if not self.sent and name == os.environ["INTERRUPT_AT"]:
            self.sent = True
            open(os.environ["INTERRUPT_SENT"], "w").close()
            os.kill(os.getpid(), int(os.environ["INTERRUPT_SIGNAL"]))
        return None

sys.meta_path.insert(0, _SignalAtImport())
'''

#: Modules of the command's start-up, from the first after the handlers are in place to
#: the last before guarded()'s try, and one inside it.
START_UP = [("shearzone_graph._signals", signal.SIGINT), ("shearzone_graph.cli.kit", signal.SIGINT),
            ("shearzone_graph.cli.run", signal.SIGINT), ("shearzone_graph.cli.tools", signal.SIGINT),
            ("shearzone_graph.environment", signal.SIGINT),
            ("shearzone_graph.cli.outputs", signal.SIGTERM),
            ("shearzone_graph.cli.sweep", signal.SIGHUP)]


@pytest.mark.parametrize("module, sig", START_UP, ids=[f"{m.split('.')[-1]}-{s.name}"
                                                       for m, s in START_UP])
def test_a_signal_during_the_start_up_imports_is_one_line(module, sig, tmp_path):
    """A signal that landed in the imports before the handler gave a traceback now and then
    (here every time: the signal is sent from inside the import of ``module``)."""
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SITECUSTOMIZE)
    sent = tmp_path / "sent"
    env = {**ENV, "PYTHONPATH": f"{site}{os.pathsep}{ENV['PYTHONPATH']}",
           "INTERRUPT_AT": module, "INTERRUPT_SENT": str(sent), "INTERRUPT_SIGNAL": str(int(sig))}
    proc = start([*CLI, "run", "--split-radius", "12", "--fill-height", "6", "--bands",
                  "100000", "--out", "o", "--no-figure"], tmp_path, "start", env=env)
    err = finish(proc)
    assert sent.exists(), f"{module} was never imported"
    what = "interrupted" if sig == signal.SIGINT else f"stopped by {sig.name}"
    assert (proc.returncode, err) == (128 + sig, f"shearzone run: {what}\n")


def test_the_console_script_is_the_command_too(tmp_path):
    """The same, through a console script like the one pip writes (named ``shearzone``)."""
    script = tmp_path / "shearzone"
    script.write_text("import sys\nfrom shearzone_graph.cli import main\n"
                      "if __name__ == '__main__':\n    sys.exit(main())\n")
    site = tmp_path / "site"
    site.mkdir()
    (site / "sitecustomize.py").write_text(SITECUSTOMIZE)
    env = {**ENV, "PYTHONPATH": f"{site}{os.pathsep}{ENV['PYTHONPATH']}",
           "INTERRUPT_AT": "shearzone_graph.cli.kit", "INTERRUPT_SENT": str(tmp_path / "sent"),
           "INTERRUPT_SIGNAL": str(int(signal.SIGINT))}
    proc = start([sys.executable, str(script), "run", "--split-radius", "12", "--bands",
                  "100000", "--out", "o", "--no-figure"], tmp_path, "script", env=env)
    err = finish(proc)
    assert (proc.returncode, err) == (130, "shearzone run: interrupted\n")


def test_the_signal_tests_pass_with_ctrl_c_ignored(tmp_path):
    """tests/unit/test_signals.py failed when pytest itself was started with SIGINT ignored
    (as under nohup or &): each of its tests now puts Python's Ctrl-C handler in place."""
    p = subprocess.run([sys.executable, "-m", "pytest", str(REPO / "tests/unit/test_signals.py"),
                        "-q", "-p", "no:randomly", "-p", "no:cacheprovider", "-n", "0",
                        "-k", "held_interrupt or blocked_in_the_mask or not_wanted or compiles_whole or 0.3"],
                       env=ENV, capture_output=True, text=True, timeout=300, cwd=tmp_path,
                       preexec_fn=_dispositions(ignore=(signal.SIGINT,)))
    assert p.returncode == 0, p.stdout[-3000:]
