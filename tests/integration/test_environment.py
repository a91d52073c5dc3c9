"""The environment as hostile as the input: every variable the package reads, and every Dask
scheduler address, is checked in one line (status 2) before any work, never a traceback.

Generators: each variable of :data:`shearzone_graph.environment.VARIABLES` times a set of
bad values (empty, text, negative, huge, 1e400, NaN, control characters, unicode), and
hypothesis over any text; scheduler addresses over schemes, hosts and ports. The connection
cases use ``SHEARZONE_SCHEDULER_TIMEOUT=1`` so the default run does not wait 20 s a case.
"""

import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import shearzone_graph
from shearzone_graph import environment
from shearzone_graph.cli import main
from shearzone_graph.environment import VARIABLES, BadEnvironment

REPO = Path(shearzone_graph.__file__).resolve().parents[1]
ENV = {k: v for k, v in os.environ.items()
       if not k.startswith(("SHEARZONE_", "NUMBA_", "MPL"))}
ENV["PYTHONPATH"] = str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")
CLI = [sys.executable, "-m", "shearzone_graph.cli"]

#: Bad values, each tried on every variable.
BAD = ["text", "-5", "-5G", "1e400", "nan", "NaN", "inf", "\x01", "a\nb", "\x1b[31m", "é",
       "１", "9" * 400, "0x10", "1,5"]
#: The values each variable accepts among BAD and blank (a blank value is the default).
ACCEPTS = {
    "SHEARZONE_PROG": {"text", "-5", "-5G", "1e400", "nan", "NaN", "inf", "é", "１", "0x10",
                       "1,5"},
    "SHEARZONE_READY_FILE": set(BAD),               # any path; one that fails is ignored
    "NUMBA_DISABLE_JIT": {"-5", "１", "9" * 400},  # int() takes them, as numba's reader does
}
#: Values each variable must accept.
GOOD = {"SHEARZONE_MEMORY_LIMIT": ["512M", "40G", "off", "1", "2.5G", " 64K ", "1024KiB"],
        "SHEARZONE_SCHEDULER_TIMEOUT": ["20", "0.5", "1e1"],
        "SHEARZONE_TEST_ENGINE": ["scipy", "incremental"],
        "SHEARZONE_PROG": ["shearzone validate"],
        "SHEARZONE_READY_FILE": ["/tmp/x.ready"],
        "MPLBACKEND": ["agg", "Agg", "pdf", "module://matplotlib_inline.backend_inline"],
        "NUMBA_DISABLE_JIT": ["0", "1"]}


@pytest.fixture
def clean_env(monkeypatch, tmp_path):
    for k in list(os.environ):
        if k in VARIABLES:
            monkeypatch.delenv(k)
    monkeypatch.chdir(tmp_path)   # a ready file of an odd name lands here


def _refused_in_one_line(rc, err, *words):
    assert rc == 2, (rc, err)
    assert err.count("\n") == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, (w, err)


@pytest.mark.parametrize("name", sorted(VARIABLES))
def test_every_variable_times_every_bad_value(name, clean_env, monkeypatch, capsys):
    """The one checker, through the command: a refused value is one line naming the variable
    and showing the value (escaped), status 2, before the command does anything."""
    for raw in ["", "   "] + BAD:
        monkeypatch.setenv(name, raw)
        accepted = not raw.strip() or raw in ACCEPTS.get(name, ())
        if accepted:
            environment.value(name)
            continue
        with pytest.raises(BadEnvironment) as got:
            environment.value(name)
        msg = str(got.value)
        assert msg.startswith(f"{name}=") and "\n" not in msg, msg
        assert repr(raw[:60]) in msg, msg
        # a command that would do nothing else wrong here: refused before it starts
        rc = main(["export", str(Path("missing.sqlite"))])
        _refused_in_one_line(rc, capsys.readouterr().err, f"{name}=")
    for raw in GOOD[name]:
        monkeypatch.setenv(name, raw)
        environment.value(name)


@settings(max_examples=30, deadline=None)
@given(name=st.sampled_from(sorted(set(VARIABLES) - {"MPLBACKEND"})), raw=st.text(max_size=40))
def test_any_text_is_a_value_or_one_line(name, raw):
    """Whatever text: a value, or BadEnvironment in one line naming the variable."""
    if "\x00" in raw:
        raw = raw.replace("\x00", "")
    old = os.environ.get(name)
    os.environ[name] = raw
    try:
        environment.value(name)
    except BadEnvironment as exc:
        assert str(exc).startswith(f"{name}=") and "\n" not in str(exc)
    finally:
        if old is None:
            del os.environ[name]
        else:
            os.environ[name] = old


def test_sizes_are_printed_in_a_unit_that_shows_them():
    """'needs about 0.0 GiB ... more than the 0.0 GiB allowed' was the message at 1 byte."""
    from shearzone_graph import Scene, Simulation
    from shearzone_graph.sizing import LatticeTooLarge

    assert environment.format_bytes(1) == "1 byte"
    assert environment.format_bytes(512) == "512 bytes"
    assert environment.format_bytes(1.25 * 2**20) == "1.25 MiB"
    assert environment.format_bytes(40 * 2**30) == "40 GiB"
    os.environ["SHEARZONE_MEMORY_LIMIT"] = "1"
    try:
        with pytest.raises(LatticeTooLarge) as got:
            Simulation(Scene(split_radius=10, fill_height=5))
    finally:
        del os.environ["SHEARZONE_MEMORY_LIMIT"]
    msg = str(got.value)
    assert "0.0 GiB" not in msg and " MiB for " in msg, msg
    assert "more than the 1 byte allowed (SHEARZONE_MEMORY_LIMIT='1'; a bare number is bytes)" \
        in msg, msg


def _cli(args, env_extra, tmp_path, timeout=120):
    return subprocess.run([*CLI, *args], env={**ENV, **env_extra}, capture_output=True,
                          text=True, timeout=timeout, cwd=tmp_path)


@pytest.mark.parametrize("env_extra, words", [
    ({"SHEARZONE_MEMORY_LIMIT": "lots"}, ["SHEARZONE_MEMORY_LIMIT='lots'"]),
    ({"SHEARZONE_MEMORY_LIMIT": "1e400"}, ["SHEARZONE_MEMORY_LIMIT='1e400'"]),
    ({"MPLBACKEND": "garbage"}, ["MPLBACKEND='garbage'", "backend"]),
    ({"NUMBA_NUM_THREADS": "0"}, ["NUMBA_NUM_THREADS='0'"]),
    ({"NUMBA_OPT": "abc"}, ["NUMBA_OPT='abc'"]),
])
def test_a_bad_variable_stops_the_command_before_any_work(env_extra, words, tmp_path):
    """In a real process (numba's switches are read by numba's import, matplotlib's backend
    by matplotlib's, which used to fail after the run): one line, status 2, nothing written;
    a sweep on two workers too."""
    run = _cli(["run", "--split-radius", "6", "--fill-height", "3", "--bands", "20",
                "--replicas", "2", "--jobs", "2", "--out", "o"], env_extra, tmp_path)
    _refused_in_one_line(run.returncode, run.stderr, "shearzone run: error:", *words)
    assert not (tmp_path / "o").exists()
    if "SHEARZONE_MEMORY_LIMIT" in env_extra:
        (tmp_path / "g.toml").write_text("[sweep]\nR_s = [6, 8]\nH = 3\nbands = 20\n")
        sweep = _cli(["sweep", "g.toml", "--store", "s.sqlite", "--jobs", "2"], env_extra,
                     tmp_path)
        _refused_in_one_line(sweep.returncode, sweep.stderr, *words)
        assert not (tmp_path / "s.sqlite").exists()


# --- numba's debugging switch ----------------------------------------------------------------
def test_a_plain_function_is_left_as_it_is_by_the_compile_guard():
    """NUMBA_DISABLE_JIT=1 makes njit give the function back: the guard that wraps numba's
    dispatcher raised AttributeError '_compile_for_args' on every engine."""
    from shearzone_graph._jit import _compiled_whole

    def f(x):
        return x + 1

    assert _compiled_whole(f) is f and f(1) == 2


ENGINES_WITHOUT_JIT = r"""
import json, sys
from shearzone_graph import Scene, simulate
out = {}
for engine, paths in [("scipy", "free"), ("networkx", "free"), ("dag", "directed"),
                      ("incremental", "free"), ("incremental", "directed"),
                      ("dag-numba", "directed"), ("auto", "directed")]:
    r = simulate(Scene(split_radius=8, fill_height=4, disorder=0.5, paths=paths), bands=12,
                 engine=engine, rng=3, progress=False)
    out[f"{engine}/{paths}"] = [repr(r.surface.position), repr(r.surface.width), repr(r.m)]
print(json.dumps(out))
"""


def test_every_engine_runs_with_numba_switched_off(tmp_path):
    """NUMBA_DISABLE_JIT=1: every engine runs (the compiled ones as plain Python) and gives
    the numbers the compiled kernels give."""
    from shearzone_graph._jit import numba_missing

    if numba_missing():
        pytest.skip(f"numba is not usable here ({numba_missing()}): nothing to switch off")
    off = subprocess.run([sys.executable, "-c", ENGINES_WITHOUT_JIT], capture_output=True,
                         text=True, timeout=300, env={**ENV, "NUMBA_DISABLE_JIT": "1"})
    assert off.returncode == 0, off.stderr[-2000:]
    on = subprocess.run([sys.executable, "-c", ENGINES_WITHOUT_JIT], capture_output=True,
                        text=True, timeout=300, env=ENV)
    assert on.returncode == 0, on.stderr[-2000:]
    assert json.loads(off.stdout) == json.loads(on.stdout)


def test_shearzone_run_works_with_numba_switched_off(tmp_path):
    """The command with its default engine, the figure included, on a small scene."""
    p = _cli(["run", "--split-radius", "10", "--bands", "40", "--out", "o", "--json", "r.json"],
             {"NUMBA_DISABLE_JIT": "1"}, tmp_path)
    assert p.returncode == 0 and p.stderr == "", p.stderr[-2000:]
    assert (tmp_path / "o" / "figure.png").exists()
    assert json.loads((tmp_path / "r.json").read_text())["bands"] == 40


# --- matplotlib's folder ---------------------------------------------------------------------
def test_a_home_that_cannot_be_written_leaves_stderr_quiet(tmp_path):
    """matplotlib warned twice ('mkdir -p failed', 'created a temporary cache directory')
    when its folders could not be written; the command now gives it a private folder."""
    home = tmp_path / "home-is-a-file"
    home.write_text("")          # a file: nothing under it can be made, not even by root
    env = {"HOME": str(home / "user")}
    p = _cli(["run", "--split-radius", "6", "--fill-height", "3", "--bands", "20",
              "--replicas", "1", "--out", "o"], env, tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stderr == "", p.stderr
    assert (tmp_path / "o" / "figure.png").exists()


def test_the_folder_check_creates_nothing(tmp_path):
    assert environment._writable(str(tmp_path / "a" / "b"))
    assert not (tmp_path / "a").exists()
    (tmp_path / "f").write_text("")
    assert not environment._writable(str(tmp_path / "f" / "x"))


# --- Dask scheduler addresses ----------------------------------------------------------------

SCHEMES = ["tcp", "tls", "ucx", "inproc", "ws", "wss", "garbage", "TCP", ""]
HOSTS = ["127.0.0.1", "localhost", "[::1]", "::1", "", "bad host", "a..b", "é.example"]
PORTS = ["1", "0", "65535", "65536", "-1", "x", "", " 8786"]


def _address_cases():
    for scheme in SCHEMES:
        for host in HOSTS:
            for port in PORTS:
                yield (f"{scheme}://" if scheme else "") + host + (f":{port}" if port else "")


def test_every_address_is_checked_in_full_before_any_contact():
    from shearzone_graph.executor import scheduler_address

    ok = {}
    for addr in _address_cases():
        try:
            ok[addr] = scheduler_address(addr)
        except ValueError as exc:
            assert "\n" not in str(exc) and str(exc), (addr, exc)
            continue
        scheme = ok[addr].split("://")[0]
        assert scheme in ("tcp", "tls", "ws", "wss"), (addr, ok[addr])
        port = int(ok[addr].rsplit(":", 1)[1])
        assert 1 <= port <= 65535
    assert ok["127.0.0.1:1"] == "tcp://127.0.0.1:1"
    assert ok["tcp://[::1]:65535"] == "tcp://[::1]:65535"
    assert ok["TCP://localhost"] == "tcp://localhost:8786"
    for refused in ("ucx://127.0.0.1:1", "inproc://127.0.0.1:1", "tcp://127.0.0.1:0",
                    "tcp://127.0.0.1:65536", "tcp://127.0.0.1:-1", "tcp://127.0.0.1:x",
                    "tcp://:1", "tcp://::1:1", "garbage://127.0.0.1:1", "", "tcp://bad host:1"):
        assert refused not in ok, refused


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=40) | st.from_regex(r"[a-z]{0,5}://[\w.\[\]:-]{0,20}", fullmatch=True))
def test_any_text_as_an_address_is_an_address_or_one_line(text):
    from shearzone_graph.executor import scheduler_address

    try:
        scheduler_address(text)
    except ValueError as exc:
        assert "\n" not in str(exc)


@pytest.fixture
def silent_listener():
    """A TCP port that accepts connections and never says a word."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held, stop = [], threading.Event()

    def accept():
        srv.settimeout(0.1)
        while not stop.is_set():
            try:
                held.append(srv.accept()[0])
            except OSError:
                pass

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    stop.set()
    t.join()
    for c in held:
        c.close()
    srv.close()


def _grid(tmp_path):
    g = tmp_path / "g.toml"
    g.write_text("[sweep]\nR_s = 6\nH = 3\nbands = 20\n")
    return g


@pytest.mark.parametrize("address, words", [
    ("tls://127.0.0.1:1", ["needs TLS"]),
    ("ucx://127.0.0.1:1", ["ucx://"]),
    ("inproc://127.0.0.1:1", ["inproc://"]),
    ("tcp://127.0.0.1:65536", ["65536"]),
    ("tcp://:8786", ["no host"]),
    ("", ["not an address"]),
    ("tcp://127.0.0.1:1", ["cannot connect", "within 1 s"]),
    ("ws://127.0.0.1:1", ["cannot connect"]),
    ("tcp://[::1]:1", ["cannot connect"]),
])
def test_a_bad_scheduler_is_one_line_and_no_store(address, words, tmp_path, monkeypatch,
                                                  capsys):
    pytest.importorskip("distributed", reason="the dask extra is not installed "
                                              "(pip install 'dask[distributed]')")
    monkeypatch.setenv("SHEARZONE_SCHEDULER_TIMEOUT", "1")
    g = _grid(tmp_path)
    rc = main(["sweep", str(g), "--store", str(tmp_path / "s.sqlite"), "--scheduler", address])
    _refused_in_one_line(rc, capsys.readouterr().err, "--scheduler", *words)
    assert not (tmp_path / "s.sqlite").exists()


def test_a_scheduler_that_accepts_and_never_answers_is_given_up_on(tmp_path, silent_listener):
    """It held a sweep past 110 s (the handshake had no time-out); now one line after the
    time-out (1 s here, through SHEARZONE_SCHEDULER_TIMEOUT; 20 s by default)."""
    pytest.importorskip("distributed", reason="the dask extra is not installed "
                                              "(pip install 'dask[distributed]')")
    g = _grid(tmp_path)
    try:
        p = _cli(["sweep", str(g), "--store", "s.sqlite", "--scheduler", silent_listener],
                 {"SHEARZONE_SCHEDULER_TIMEOUT": "1"}, tmp_path, timeout=60)
    except subprocess.TimeoutExpired:
        raise AssertionError("the sweep still waited for the scheduler after 60 s") from None
    _refused_in_one_line(p.returncode, p.stderr, "accepted the connection but gave no answer "
                         "within 1 s")
    assert not (tmp_path / "s.sqlite").exists()
