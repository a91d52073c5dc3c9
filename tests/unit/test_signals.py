"""The one rule for holding Ctrl-C and SIGTERM over a stretch that must not be cut."""

import os
import signal
import threading

import pytest

from shearzone_graph._signals import held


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


def test_not_wanted_holds_nothing():
    with pytest.raises(KeyboardInterrupt):
        with held(False):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):   # the handler runs at the next bytecode boundary
                pass
            raise AssertionError("the interrupt was held")
