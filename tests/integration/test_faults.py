"""Faults: sweeps killed at random moments, workers that die, full disks, unwritable folders.

After any of them, the store holds whole runs only (never half a run, never a
run twice), rerunning the sweep completes it, and the completed store equals
the store of an uninterrupted sweep. Kill times are drawn from a fixed seed;
``--full`` repeats each signal more often.
"""

import os
import re
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import psutil  # a test dependency (the test extra): its absence fails, never skips

import shearzone_graph
from shearzone_graph.cli import READY_ENV, main
from shearzone_graph.config import sweep_grid
from shearzone_graph.store import ARRAY_FIELDS, SCALAR_COLUMNS, TIMING_COLUMNS, ResultStore
from shearzone_graph.sweep import LocalExecutor, run_sweep

REPO = Path(shearzone_graph.__file__).resolve().parents[1]
ENV = dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))
GRID = """
[sweep]
R_s = [10, 12, 14, 16]
H = [4, 6]
alpha = 0.5
bands = 300
seed = 3
"""
N_RUNS = 8
KILL_LOG = []   # (signal, seconds after start, runs stored at the kill, outcome)


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    p = tmp_path_factory.mktemp("grid") / "grid.toml"
    p.write_text(GRID)
    return p


@pytest.fixture(scope="module")
def reference(grid, tmp_path_factory):
    """The store of an uninterrupted sweep."""
    path = tmp_path_factory.mktemp("ref") / "ref.sqlite"
    with ResultStore(path) as st:
        rep = run_sweep(sweep_grid(grid), st, LocalExecutor(1), progress=False)
    assert rep.done == N_RUNS and rep.ok
    return contents(path)


def contents(path):
    """Physics of every stored run (no timings, no dates, no file names)."""
    keep = [c for c in SCALAR_COLUMNS if c not in TIMING_COLUMNS]
    con = sqlite3.connect(f"{Path(path).resolve().as_uri()}?mode=ro", uri=True)
    try:
        assert con.execute("PRAGMA integrity_check").fetchone() == ("ok",)
        n, distinct = con.execute("SELECT COUNT(*), COUNT(DISTINCT key) FROM runs").fetchone()
        assert n == distinct, "a run stored twice"
        per_run = dict(con.execute("SELECT key, COUNT(*) FROM arrays GROUP BY key"))
        runs = {r[0]: r[1:] for r in con.execute(f"SELECT key, {', '.join(keep)} FROM runs")}
        assert set(per_run) == set(runs), "arrays without their run, or a run without arrays"
        assert set(per_run.values()) <= {len(ARRAY_FIELDS)}, "half a run stored"
        arrays = {(k, name): bytes(b) for k, name, b in
                  con.execute("SELECT key, name, npy FROM arrays")}
    finally:
        con.close()
    return runs, arrays


def stored(path) -> int:
    try:
        con = sqlite3.connect(f"{Path(path).resolve().as_uri()}?mode=ro", uri=True,
                              timeout=0.05)
        try:
            return con.execute("SELECT COUNT(*) FROM runs").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def sweep_cmd(grid, store, jobs=2):
    return [sys.executable, "-m", "shearzone_graph.cli", "sweep", str(grid), "--store",
            str(store), "--jobs", str(jobs)]


def start(grid, store, jobs=2, cmd=None):
    """The sweep CLI in its own session (a group kill takes the workers, as a batch
    system's would); output goes to files, which orphans cannot hold open.

    The command creates ``proc.ready`` once it answers signals in one line
    (``SHEARZONE_READY_FILE``); :func:`wait_ready` waits for it.
    """
    out = open(f"{store}.out", "w")
    err = open(f"{store}.err", "w")
    ready = Path(f"{store}.ready")
    proc = subprocess.Popen(cmd or sweep_cmd(grid, store, jobs),
                            env={**ENV, READY_ENV: str(ready)}, start_new_session=True,
                            stdout=out, stderr=err, text=True)
    out.close()
    err.close()
    proc.out_path, proc.err_path, proc.ready = f"{store}.out", f"{store}.err", ready
    return proc


def wait_ready(proc, timeout=60.0):
    """Wait until the command has started (its ready file exists), however loaded the machine."""
    deadline = time.monotonic() + timeout
    while not proc.ready.exists():
        assert proc.poll() is None, f"exited with {proc.returncode} before it was ready"
        assert time.monotonic() < deadline, "not ready after {timeout} s"
        time.sleep(0.01)


def session_alive(pid):
    """Processes of the session ``pid`` led that are still running."""
    alive = []
    for p in psutil.process_iter(["pid"]):
        try:
            if os.getsid(p.pid) == pid and p.status() != psutil.STATUS_ZOMBIE:
                alive.append(p)
        except (ProcessLookupError, psutil.NoSuchProcess, PermissionError):
            pass
    return alive


def reap(proc, grace=2.0):
    """Wait for the sweep, then for its session to empty; kill what is left.

    Returns the number of processes still alive ``grace`` seconds after the
    sweep itself ended (orphaned pool processes). Sets ``proc.out``/``proc.err``.
    """
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:  # pragma: no cover - a hang is itself the failure
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise AssertionError("sweep did not stop after the signal") from None
    deadline = time.monotonic() + grace
    while session_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    orphans = len(session_alive(proc.pid))
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.out, proc.err = Path(proc.out_path).read_text(), Path(proc.err_path).read_text()
    return orphans


def resume_and_compare(grid, store, reference, capsys=None):
    """Run the same sweep again until it is complete; its store equals the reference.

    With ``capsys``, in this process and on one worker (the command line is the same, and
    what a rerun must find in the store does not depend on how it is run): no interpreter
    and no fork server to start for every kill."""
    if capsys is None:
        done = subprocess.run(sweep_cmd(grid, store), env=ENV, capture_output=True, text=True,
                              timeout=120)
        assert done.returncode == 0, done.stderr
    else:
        capsys.readouterr()
        assert main(sweep_cmd(grid, store, jobs=1)[3:]) == 0, capsys.readouterr().err
    assert contents(store) == reference


# --- signals at random moments --------------------------------------------------------------
SIGNALS = {"SIGKILL": (signal.SIGKILL, True), "SIGTERM": (signal.SIGTERM, False),
           "SIGINT": (signal.SIGINT, True)}   # Ctrl-C reaches the whole foreground group


def kill_times(name, n):
    rng = np.random.default_rng([2007, sum(map(ord, name))])
    # seconds after the sweep is ready: from its imports to past the typical end of its runs
    return rng.uniform(0.0, 2.4, size=n)


def interrupt_once(grid, tmp_path, reference, name, delay, capsys=None):
    sig, group = SIGNALS[name]
    store = tmp_path / f"{name}-{delay:.3f}.sqlite"
    proc = start(grid, store)
    wait_ready(proc)
    time.sleep(delay)
    at_kill = stored(store)
    if proc.poll() is None:
        (os.killpg if group else os.kill)(proc.pid, sig)
    orphans = reap(proc)
    before = contents(store) if store.exists() and store.stat().st_size else ({}, {})
    # what was stored before the kill is still there, and is what a clean sweep stores
    runs, arrays = before
    assert len(runs) >= at_kill
    assert all(reference[0][k] == v for k, v in runs.items())
    assert all(reference[1][k] == v for k, v in arrays.items())
    if name == "SIGINT" and proc.returncode != 0:
        assert proc.returncode == 130 and proc.err.endswith("shearzone sweep: interrupted\n"), \
            proc.err
        assert "Traceback" not in proc.err, proc.err
    if name == "SIGTERM" and proc.returncode != 0:
        assert proc.returncode == 143 and "shearzone sweep: stopped by SIGTERM" in proc.err, \
            proc.err
        assert "Traceback" not in proc.err, proc.err
    resume_and_compare(grid, store, reference, capsys)
    KILL_LOG.append((name, round(float(delay), 2), len(runs), proc.returncode, orphans))
    if name != "SIGTERM":  # SIGTERM's orphans: see test_sigterm_leaves_no_orphans
        assert orphans == 0, f"{orphans} processes outlived the sweep after {name}"
    return len(runs)


@pytest.mark.parametrize("name", sorted(SIGNALS))
def test_interrupted_sweep_resumes_with_nothing_lost_or_doubled(grid, tmp_path, reference,
                                                                name, capsys):
    """One kill time per signal here (the first resume as a user would, in a new process),
    and one more in the quick form of the next test."""
    partial = [interrupt_once(grid, tmp_path, reference, name, d)
               for d in kill_times(name, 1)]
    assert all(0 <= n <= N_RUNS for n in partial)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(SIGNALS))
def test_interrupted_sweep_many_kill_times(grid, tmp_path, reference, name, full, capsys):
    delays = kill_times(name, 13 if full else 2)[1:]
    partial = [interrupt_once(grid, tmp_path, reference, name, d, capsys) for d in delays]
    if full:  # the kill times cover the sweep: some kills land mid-way
        assert any(0 < n < N_RUNS for n in partial), partial


def test_sigterm_leaves_no_orphans(grid, tmp_path):
    store = tmp_path / "orphans.sqlite"
    proc = start(grid, store)
    deadline = time.monotonic() + 30
    while not _workers(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGTERM)
    assert reap(proc, grace=5.0) == 0


# --- a worker that dies ---------------------------------------------------------------------
def _workers(pid):
    """Pool workers: processes of the sweep's session that are grandchildren (fork server's)."""
    me = psutil.Process(pid)
    kids = {p.pid for p in me.children()}
    return [p for p in me.children(recursive=True) if p.ppid() in kids]


def test_a_worker_killed_mid_run_is_reported_not_dropped(grid, tmp_path, reference, capsys):
    store = tmp_path / "worker.sqlite"
    proc = start(grid, store)
    deadline = time.monotonic() + 30
    victims = []
    while not victims and time.monotonic() < deadline and proc.poll() is None:
        victims = _workers(proc.pid)
        time.sleep(0.05)
    assert victims, "no pool worker appeared"
    time.sleep(0.3)   # mid-run
    victims[0].kill()
    reap(proc)
    out, err = proc.out, proc.err
    # every planned run is accounted for: stored, or reported as failed
    line = [ln for ln in out.splitlines() if ln.startswith("done ")][-1]
    words = line.replace(",", "").split()
    done, skipped, failed = int(words[1]), int(words[3]), int(words[5])
    assert done + skipped + failed == N_RUNS, line
    assert failed >= 1 and proc.returncode == 1, (line, err)
    assert "run failed" in err
    assert stored(store) == done
    resume_and_compare(grid, store, reference, capsys)


# --- full disks -----------------------------------------------------------------------------
@pytest.fixture
def small_result():
    from shearzone_graph import Scene, simulate

    return simulate(Scene(12, 6), bands=120, rng=np.random.SeedSequence(1, spawn_key=(0, 0)),
                    progress=False)


def test_full_store_raises_and_keeps_what_it_had(tmp_path, small_result):
    """SQLite's max_page_count stands in for a full disk (SQLITE_FULL on the next page)."""
    path = tmp_path / "full.sqlite"
    with ResultStore(path) as st:
        st.put("a" * 64, small_result, {"bands": 120})
        pages = st.conn.execute("PRAGMA page_count").fetchone()[0]
        st.conn.execute(f"PRAGMA max_page_count = {pages}")
        # the error is raised (as a StoreError: test_full_store_is_a_store_error below)
        with pytest.raises((sqlite3.OperationalError, ValueError)):
            st.put("b" * 64, small_result, {"bands": 120})
        assert st.keys() == {"a" * 64}
        assert st.integrity_check() == "ok"
    before = contents(path)
    with ResultStore(path) as st:   # room again: the failed run goes in whole
        assert st.put("b" * 64, small_result, {"bands": 120})
    after = contents(path)
    assert set(after[0]) == {"a" * 64, "b" * 64} and after[0]["a" * 64] == before[0]["a" * 64]


def test_full_store_is_a_store_error(tmp_path, small_result):
    from shearzone_graph.store import StoreError

    with ResultStore(tmp_path / "full.sqlite") as st:
        st.put("a" * 64, small_result, {"bands": 120})
        pages = st.conn.execute("PRAGMA page_count").fetchone()[0]
        st.conn.execute(f"PRAGMA max_page_count = {pages}")
        with pytest.raises(StoreError, match="full"):
            st.put("b" * 64, small_result, {"bands": 120})


def _mount_tmpfs(where: Path, opts: str) -> bool:
    where.mkdir(parents=True, exist_ok=True)
    if os.geteuid() != 0 or not Path("/bin/mount").exists() and not Path("/usr/bin/mount").exists():
        return False
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", opts, "tmpfs", str(where)],
                       capture_output=True)
    return r.returncode == 0


@pytest.fixture
def tiny_disk(tmp_path):
    where = tmp_path / "tiny"
    if not _mount_tmpfs(where, "size=96k"):
        pytest.skip("needs a 96 KiB disk to fill: mounting a tmpfs needs root (or a user "
                    "namespace); run the suite as root to test the full-disk case")
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False)


def test_sweep_onto_a_full_disk_is_reported_and_resumable(grid, tiny_disk, reference, tmp_path,
                                                         capsys):
    store = tiny_disk / "s.sqlite"
    # the command weighs the room its runs need first: refused before any run, no store left
    proc = subprocess.run(sweep_cmd(grid, store, jobs=1), env=ENV, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "free" in proc.stderr and "nothing was run" in proc.stderr, proc.stderr
    assert list(tiny_disk.iterdir()) == []
    # a disk that fills during the sweep (here the API, which does not weigh the room): the
    # run being stored is refused as a StoreError, the runs before it are whole
    from shearzone_graph.store import StoreError

    with ResultStore(store) as st, pytest.raises(StoreError, match="full"):
        run_sweep(sweep_grid(grid), st, LocalExecutor(1), progress=False)
    partial = contents(store)
    assert 0 < len(partial[0]) < N_RUNS
    assert all(reference[0][k] == v for k, v in partial[0].items())
    # move the store to a disk with room and finish there
    moved = tmp_path / "moved.sqlite"
    moved.write_bytes(store.read_bytes())
    resume_and_compare(grid, moved, reference, capsys)


@pytest.fixture
def readonly_dir(tmp_path):
    where = tmp_path / "ro"
    if os.geteuid() != 0:
        where.mkdir()
        where.chmod(0o500)
        yield where
        where.chmod(0o700)
        return
    if not _mount_tmpfs(where, "ro,size=64k"):
        pytest.skip("needs an unwritable folder: this user is root (chmod does not stop root) "
                    "and cannot mount a read-only tmpfs; run as a normal user, or as root with mount")
    yield where
    subprocess.run(["umount", "-l", str(where)], check=False)


def test_unwritable_store_folder_is_reported_before_any_run(grid, readonly_dir, capsys):
    store = readonly_dir / "s.sqlite"
    assert main(["sweep", str(grid), "--store", str(store), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not writable" in err and "Traceback" not in err
    assert list(readonly_dir.iterdir()) == []


def test_store_under_a_file_is_reported(grid, tmp_path, capsys):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("x")
    assert main(["sweep", str(grid), "--store", str(blocker / "s.sqlite"), "--jobs", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert blocker.read_text() == "x"


# --- interrupts at start-up and mid-work, every subcommand ----------------------------------
def _command(name, tmp_path, grid):
    cli = [sys.executable, "-m", "shearzone_graph.cli"]
    # the sweep of the fault tests' grid can end within 1.5 s on a fast machine: here its
    # runs are long enough to be interrupted mid-work
    long_grid = tmp_path / "long.toml"
    long_grid.write_text(GRID.replace("bands = 300", "bands = 100000"))
    return {
        "run": [*cli, "run", "--split-radius", "12", "--fill-height", "6", "--bands", "100000",
                "--out", str(tmp_path / "run")],
        "sweep": [*cli, "sweep", str(long_grid), "--store", str(tmp_path / "s.sqlite"),
                  "--jobs", "2"],
        "continuum": [*cli, "continuum", "--out", str(tmp_path / "c.csv"), "--jobs", "1"],
        "validate": [*cli, "validate", "run", "fig2", "--out", str(tmp_path / "v"), "--jobs",
                     "1"],
    }[name]


@pytest.mark.parametrize("name", ["run", "sweep", "continuum", "validate"])
@pytest.mark.parametrize("sig, after", [(signal.SIGINT, 0.0), (signal.SIGTERM, 0.0),
                                        (signal.SIGINT, 1.5)])
def test_an_interrupt_gets_one_line_at_any_moment(name, sig, after, grid, tmp_path):
    """0 s after ready: the command is still importing; 1.5 s: it is computing."""
    proc = start(grid, tmp_path / name, cmd=_command(name, tmp_path, grid))
    wait_ready(proc)
    time.sleep(after)
    assert proc.poll() is None, "finished before the signal"
    if sig == signal.SIGINT:
        os.killpg(proc.pid, sig)          # Ctrl-C: the terminal signals the foreground group
    else:
        os.kill(proc.pid, sig)            # kill PID
    # nothing outlives the command: not its workers, not a tool it was starting
    assert reap(proc, grace=5.0) == 0, f"processes outlived shearzone {name}"
    what = "interrupted" if sig == signal.SIGINT else "stopped by SIGTERM"
    assert proc.returncode == 128 + sig, (proc.returncode, proc.err)
    assert proc.err == f"shearzone {name}: {what}\n", proc.err


def test_an_interrupted_run_writes_its_checkpoint_and_continues(tmp_path):
    ck = tmp_path / "run.ckpt"
    out = tmp_path / "o"
    cmd = [sys.executable, "-m", "shearzone_graph.cli", "run", "--split-radius", "12",
           "--fill-height", "6", "--bands", "100000", "--seed", "5", "--checkpoint", str(ck),
           "--out", str(out), "--no-figure"]
    proc = start(None, tmp_path / "run", cmd=[*cmd, "-v"])
    wait_ready(proc)
    # into the bands (the first save is after 60 s): -v says when they start, however
    # loaded the machine; then a few hundred bands
    deadline = time.monotonic() + 60
    while "running 100000 bands" not in Path(proc.err_path).read_text():
        assert proc.poll() is None and time.monotonic() < deadline, "the bands never started"
        time.sleep(0.02)
    time.sleep(0.5)
    assert proc.poll() is None
    os.killpg(proc.pid, signal.SIGINT)
    reap(proc)
    assert proc.returncode == 130, proc.err
    last = proc.err.splitlines()[-1]
    assert last.startswith(f"shearzone run: interrupted; checkpoint '{ck}' holds "), proc.err
    assert re.search(r" bands?; the same command continues from there$", last), last
    assert "Traceback" not in proc.err and proc.err.count("shearzone run: interrupted") == 1
    held = int(last.split(" holds ")[1].split()[0])
    assert held > 0 and ck.exists()
    assert not out.exists()              # nothing half-made
    # the same command, asking for a few more bands, continues from there
    more = [c if c != "100000" else str(held + 20) for c in cmd]
    done = subprocess.run(more, env=ENV, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"{held + 20} bands" in done.stdout


def test_an_interrupt_inside_an_import_acts_when_the_import_is_done(tmp_path):
    """A signal that lands in an import left numpy half loaded ("cannot load module more than
    once per process": a traceback) or was turned into an ImportError that an optional
    import swallowed (the run went on): the console script now lets the import finish."""
    (tmp_path / "slow_module.py").write_text(
        "import os, signal, time\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "time.sleep(0.05)\n"
        "DONE = True\n")
    script = (
        "import sys\n"
        "from shearzone_graph.cli import _exit\n"
        "_exit.install_signal_handlers(announce=False, defer=True)\n"
        "try:\n"
        "    import slow_module\n"
        "except _exit.Interrupted as exc:\n"
        "    print('interrupted after the import:', sys.modules['slow_module'].DONE, exc.signum)\n")
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True,
                          text=True, timeout=60,
                          env={**ENV, "PYTHONPATH": f"{tmp_path}{os.pathsep}{ENV['PYTHONPATH']}"})
    assert proc.stdout == f"interrupted after the import: True {int(signal.SIGTERM)}\n", \
        proc.stdout + proc.stderr
