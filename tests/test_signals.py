"""The shared signal helpers: SIGTERM as KeyboardInterrupt inside a block, SIGINT/SIGTERM held around a write, and
SIGINT/SIGTERM as a stop flag."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import threading

import pytest

from isac_cosim.signals import DeferredSignals, SigtermAsInterrupt, StopFlag

posix_only = pytest.mark.skipif(not hasattr(signal, "pthread_sigmask"), reason="needs POSIX signal masks")


@pytest.fixture()
def default_sigterm():
    old = signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield
    signal.signal(signal.SIGTERM, old)


SELF_TERM = textwrap.dedent("""
    import os, signal
    from isac_cosim.signals import SigtermAsInterrupt
    try:
        with SigtermAsInterrupt():
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):
                pass
        print("not interrupted")
    except KeyboardInterrupt as exc:
        print("interrupted:", exc, signal.getsignal(signal.SIGTERM) is signal.SIG_DFL)
""")


def test_sigterm_raises_keyboard_interrupt_inside_the_block_and_the_default_returns() -> None:
    proc = subprocess.run([sys.executable, "-c", SELF_TERM], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, (proc.returncode, proc.stderr)
    assert proc.stdout.strip() == f"interrupted: signal {int(signal.SIGTERM)} True"


def test_a_handler_of_the_application_is_left_alone_and_nesting_is_harmless(default_sigterm) -> None:
    calls = []

    def mine(signum, frame) -> None:
        calls.append(signum)

    signal.signal(signal.SIGTERM, mine)
    with SigtermAsInterrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):
            pass
    assert calls == [signal.SIGTERM] and signal.getsignal(signal.SIGTERM) is mine
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    with SigtermAsInterrupt() as outer, SigtermAsInterrupt():
        installed = signal.getsignal(signal.SIGTERM)
    assert installed is not signal.SIG_DFL and outer is not None
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_outside_the_main_thread_nothing_is_installed(default_sigterm) -> None:
    seen = []

    def worker() -> None:
        with SigtermAsInterrupt():
            seen.append(signal.getsignal(signal.SIGTERM))

    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == [signal.SIG_DFL]


@posix_only
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_deferred_signals_arrive_after_the_block(sig) -> None:
    events = []

    def note(signum, frame) -> None:
        events.append(("signal", signum))

    old = signal.signal(sig, note)
    try:
        with DeferredSignals():
            # to this thread: a process-directed kill may be taken by another thread that does not block it (a BLAS
            # or torch worker), and Python then runs the handler at once (the note in signals.DeferredSignals)
            signal.pthread_kill(threading.main_thread().ident, sig)
            for _ in range(1000):
                pass
            events.append(("end of block", None))
            assert signal.pthread_sigmask(signal.SIG_BLOCK, []) >= {signal.SIGINT, signal.SIGTERM}
        for _ in range(1000):
            pass
        assert events == [("end of block", None), ("signal", sig)]
        assert not signal.pthread_sigmask(signal.SIG_BLOCK, []) & {signal.SIGINT, signal.SIGTERM}
    finally:
        signal.signal(sig, old)


def test_the_stop_flag_names_the_first_signal_and_a_second_sigint_interrupts(default_sigterm) -> None:
    old_int = signal.getsignal(signal.SIGINT)
    with StopFlag() as stop:
        assert stop.reason is None
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):
            pass
        assert stop.reason == "SIGTERM"
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(1000):
                pass
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL and signal.getsignal(signal.SIGINT) is old_int
