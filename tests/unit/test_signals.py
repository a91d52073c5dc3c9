"""The one rule for holding Ctrl-C and SIGTERM over a stretch that must not be cut."""

import os
import signal
import sys
import threading

import pytest

from shearzone_graph._signals import held, interrupt_behind


@pytest.fixture(autouse=True)
def ctrl_c_handled():
    """Python started with SIGINT ignored (``nohup``, a job started with ``&``) installs no
    Ctrl-C handler, and these tests send Ctrl-C: each runs with Python's usual handler, and
    the ignored state comes back after it (tests/integration/test_hangup.py runs this file
    so)."""
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    if previous is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.SIG_IGN)


def test_a_held_interrupt_acts_after_the_block():
    done = []
    with pytest.raises(KeyboardInterrupt):
        with held() as seen:
            os.kill(os.getpid(), signal.SIGINT)
            done.append("rest of the block")
            assert seen == [signal.SIGINT]
    assert done == ["rest of the block"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_the_first_signal_meets_the_handler_that_was_in_place(monkeypatch):
    got = []
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))
    try:
        with held(block_sigint=True) as seen:
            os.kill(os.getpid(), signal.SIGTERM)
            assert got == [] and seen == [signal.SIGTERM]
        assert got == [signal.SIGTERM]
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == set()


def test_a_ctrl_c_blocked_in_the_mask_arrives_once_unblocked():
    with pytest.raises(KeyboardInterrupt):
        with held(block_sigint=True) as seen:
            assert signal.SIGINT in signal.pthread_sigmask(signal.SIG_BLOCK, [])
            signal.pthread_kill(threading.main_thread().ident, signal.SIGINT)   # pending
            assert seen == []
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == set()


def test_a_closed_terminal_is_held_and_an_ignored_signal_stays_ignored():
    """SIGHUP (a closed terminal) is held like SIGTERM, so a run writes its checkpoint first;
    a signal that is ignored (SIGINT in a background job) was recorded, and ended the held
    stretch (a run's band loop) for nothing."""
    got = []
    previous = signal.signal(signal.SIGHUP, lambda signum, frame: got.append(signum))
    try:
        with held() as seen:
            os.kill(os.getpid(), signal.SIGHUP)
            for _ in range(1000):
                pass
            assert seen == [signal.SIGHUP] and got == []
        assert got == [signal.SIGHUP]
    finally:
        signal.signal(signal.SIGHUP, previous)
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with held() as seen:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                pass
            assert seen == []
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, previous)


def test_not_wanted_holds_nothing():
    with pytest.raises(KeyboardInterrupt):
        with held(False):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):   # the handler runs at the next bytecode boundary
                pass
            raise AssertionError("the interrupt was held")


# --- an interrupt disguised as a SystemError ---------------------------------------------------
def _disguised(interrupt: BaseException) -> SystemError:
    """What CPython raises when a C function returns a result with an exception set: a
    SystemError caused by it (numba's dispatcher nests two)."""
    try:
        try:
            raise SystemError("_numba_unpickle returned a result with an exception set") \
                from interrupt
        except SystemError as inner:
            raise SystemError("CPUDispatcher(omega2) returned a result with an exception "
                              "set") from inner
    except SystemError as outer:
        return outer


def test_the_interrupt_behind_a_disguise_is_found():
    ki = KeyboardInterrupt()
    assert interrupt_behind(_disguised(ki)) is ki
    assert interrupt_behind(ki) is ki
    try:            # found as a context too (raised while handling it)
        try:
            raise ki
        except KeyboardInterrupt:
            raise ValueError("while cleaning up")  # noqa: B904 - the context is the point
    except ValueError as exc:
        assert interrupt_behind(exc) is ki
    assert interrupt_behind(_disguised(ValueError("a real failure"))) is None
    assert interrupt_behind(ValueError("no cause")) is None
    a, b = ValueError("a"), ValueError("b")        # a cycle ends
    a.__context__, b.__context__ = b, a
    assert interrupt_behind(a) is None


def _kernel():
    from shearzone_graph._jit import numba_missing
    if numba_missing():
        pytest.skip("numba is not installed: no compiled kernel to interrupt")
    import numpy as np

    from shearzone_graph.observables.geometry import _omega2_kernel

    k = _omega2_kernel()
    sites = np.array([[5, 0], [5, 1], [4, 2], [4, 3]], dtype=np.int64)
    kb = np.zeros((0, 2), dtype=np.int64)
    k(sites, kb, 10, 4)
    return lambda: k(sites, kb, 10, 4)


def _under_fire(call, seconds: float, stop):
    """Call ``call()`` again and again for ``seconds`` while another thread sends SIGINT
    every 0.3 ms; the handler raises only inside ``call``. Yields each exception."""
    inside = [False]

    def handler(signum, frame):
        if inside[0]:
            inside[0] = False      # once per call: never again while its exception is handled
            raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, handler)
    # an interrupt that lands in a finaliser is "ignored": it must not be sent again later
    # (the commands' hook does that, and an earlier test in this process may have set it)
    hook, sys.unraisablehook = sys.unraisablehook, sys.__unraisablehook__
    done = threading.Event()

    def fire():
        while not done.wait(0.0003):
            os.kill(os.getpid(), signal.SIGINT)

    t = threading.Thread(target=fire, daemon=True)
    t.start()
    import time
    end = time.monotonic() + seconds
    try:
        while time.monotonic() < end and not stop():
            try:
                inside[0] = True
                call()
                inside[0] = False
            except BaseException as exc:   # noqa: BLE001 - what the kernel raised is the point
                inside[0] = False
                yield exc
    finally:
        inside[0] = False
        done.set()
        t.join()
        # the thread's last SIGINT has tripped the flag by now (it is handled in the thread
        # that sent it, as kill() returns); its handler runs at the next bytecode boundary,
        # which must come before the previous handler is back
        for _ in range(1000):
            pass
        signal.signal(signal.SIGINT, previous)
        sys.unraisablehook = hook


def test_numba_disguises_a_ctrl_c_and_the_disguise_is_seen_through():
    """The fault behind a flaky CI failure, reproduced: Ctrl-C while numba's dispatcher
    unpickles its arguments' types comes out as a SystemError, whose cause chain holds
    the KeyboardInterrupt."""
    kernel = _kernel()
    disguised = []
    for exc in _under_fire(kernel, 3.0, lambda: len(disguised) >= 5):
        assert isinstance(exc, (KeyboardInterrupt, SystemError)), repr(exc)
        if isinstance(exc, SystemError):
            assert isinstance(interrupt_behind(exc), KeyboardInterrupt), repr(exc)
            disguised.append(exc)
    if not disguised:
        pytest.skip("this numba version turned no Ctrl-C into a SystemError in 3 s: there is no "
                    "disguise to see through here (the tests below still check the handling)")


def test_a_disguised_interrupt_is_an_interrupt_wherever_errors_are_reported(monkeypatch):
    """Each place that turns an exception into a report (a failed run, a failed case, a
    command's error line) lets a disguised interrupt through as the interrupt."""
    from shearzone_graph import Scene, Simulation
    from shearzone_graph.cli import _exit, kit
    from shearzone_graph.executor import LocalExecutor
    from shearzone_graph.testing import conformance, random_cases

    def disguised(*args, **kw):
        raise _disguised(KeyboardInterrupt())

    # a run in the sweep's serial executor: not "run failed", the sweep stops
    with pytest.raises(KeyboardInterrupt):
        list(LocalExecutor(jobs=1).imap_unordered(disguised, [1, 2]))
    failed = list(LocalExecutor(jobs=1).imap_unordered(
        lambda x: 1 / 0, [1]))                     # a real failure is still reported
    assert isinstance(failed[0][2], ZeroDivisionError)
    # an engine in the conformance check: not a crashed case
    with pytest.raises(KeyboardInterrupt):
        conformance(disguised, random_cases(2, rng=1))
    # a simulation: the KeyboardInterrupt that a caller's `except KeyboardInterrupt` expects
    sim = Simulation(Scene(split_radius=6, fill_height=4, disorder=0.5), rng=1)
    monkeypatch.setattr(sim, "step", disguised)
    with pytest.raises(KeyboardInterrupt) as got:
        sim.run(3)
    assert type(got.value) is KeyboardInterrupt
    # a command: its one line and 130, not a traceback (what guarded installs in this
    # process, its signal handlers and its unraisable hook, goes again after the test)
    monkeypatch.setattr(_exit, "stopping", False)
    monkeypatch.setattr(_exit, "interrupt_status", None)
    monkeypatch.setattr(sys, "unraisablehook", sys.unraisablehook)
    handlers = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        assert kit.guarded("shearzone validate", disguised) == 130
        assert _exit.interrupt_status == 130
        with pytest.raises(SystemError):          # a SystemError of its own stays an error
            kit.guarded("shearzone validate",
                        lambda: (_ for _ in ()).throw(SystemError("bug")))
    finally:
        for sig, handler in handlers.items():
            signal.signal(sig, handler)


def test_a_ctrl_c_during_a_real_run_is_always_an_interrupt():
    """Simulation.run on the compiled kernels under a stream of SIGINT: every exception
    that comes out is a KeyboardInterrupt (before the fix, some were SystemErrors)."""
    _kernel()
    from shearzone_graph import Scene, Simulation

    sim = Simulation(Scene(split_radius=30, fill_height=18, disorder=0.0), rng=3)
    sim.run(2)                                  # compiled before the fire starts
    got = []
    for exc in _under_fire(lambda: sim.run(1), 2.0, lambda: len(got) >= 200):
        got.append(exc)
    assert got, "no interrupt landed in 2 s"
    assert all(type(e) is KeyboardInterrupt for e in got), \
        sorted({type(e).__name__ for e in got})


# --- an interrupt inside numba's compiler ------------------------------------------------------
def test_a_kernel_compiles_whole_and_the_interrupt_acts_after():
    """Ctrl-C inside numba's compiler left the kernel half made ("no compiled object yet for
    <Library ...>", or a TypingError at the next call); the compilation now runs held."""
    from shearzone_graph._jit import _compiled_whole

    done = []

    def compile_for_args(*args):
        os.kill(os.getpid(), signal.SIGINT)
        for _ in range(10000):     # bytecode boundaries: a handler would run here
            pass
        done.append(args)
        return "compiled"

    import types
    fake = _compiled_whole(types.SimpleNamespace(_compile_for_args=compile_for_args))
    with pytest.raises(KeyboardInterrupt):
        fake._compile_for_args(1, 2)
    assert done == [(1, 2)]                       # the compilation ran to its end
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert _compiled_whole(types.SimpleNamespace(
        _compile_for_args=lambda x: x + 1))._compile_for_args(1) == 2


COLD_COMPILE = r"""
import os, signal, sys, tempfile, threading, time
signal.signal(signal.SIGINT, signal.default_int_handler)  # started with it ignored (nohup, &)
os.environ["NUMBA_CACHE_DIR"] = tempfile.mkdtemp()     # cold: every kernel compiles here
from shearzone_graph import Scene, minimal_band
from shearzone_graph.strength import strength_field
sc = Scene(split_radius=8, fill_height=4, disorder=0.5)
u = strength_field(sc, rng=1)
threading.Timer(float(sys.argv[1]), lambda: os.kill(os.getpid(), signal.SIGINT)).start()
try:
    minimal_band(sc, u)
    print("finished before the signal")
except KeyboardInterrupt:
    print("interrupted", repr(minimal_band(sc, u).cost))
"""


@pytest.mark.parametrize("after", [0.3, 0.6])
def test_an_interrupt_during_the_first_compilation_leaves_working_kernels(after, tmp_path):
    """A fresh process with an empty numba cache, Ctrl-C while its first band compiles: a
    KeyboardInterrupt, and the next band is the right one (here and in a warm process)."""
    _kernel()
    import subprocess

    from shearzone_graph import Scene, minimal_band
    from shearzone_graph.strength import strength_field

    sc = Scene(split_radius=8, fill_height=4, disorder=0.5)
    want = minimal_band(sc, strength_field(sc, rng=1)).cost
    got = subprocess.run([sys.executable, "-c", COLD_COMPILE, str(after)], capture_output=True,
                         text=True, timeout=300, cwd=tmp_path)
    assert got.returncode == 0, got.stderr
    out = got.stdout.strip()
    if out == "finished before the signal":
        pytest.skip(f"the cold compilation ended within {after} s on this machine: the signal came "
                    "after it, so there was no compilation to interrupt")
    assert out == f"interrupted {want!r}", (out, got.stderr)
