"""Signal handling shared by the runner and the recorder (bottom layer: imports nothing from ``isac_cosim``).

* :class:`SigtermAsInterrupt`: inside the block, SIGTERM raises ``KeyboardInterrupt``, so ``kill PID`` shuts a
  run down as cleanly as Ctrl-C (``finally`` blocks run, the log is finished and indexed). Without it Python
  dies on SIGTERM without running any ``finally`` (research note mcap-logging-study §3).
* :class:`DeferredSignals`: SIGINT and SIGTERM are held while the block runs and delivered right after it, so
  the ``KeyboardInterrupt`` cannot land in the middle of a write (e.g. inside the mcap ``Writer``, leaving a torn
  record in its open chunk). Costs two ``pthread_sigmask`` calls per block.
* :class:`StopFlag`: SIGINT and SIGTERM only set a flag, which a loop checks where stopping is safe (the trainer,
  after each iteration); a second SIGINT interrupts at once.
* :func:`ignore_interrupt`: a worker process ignores SIGINT (Ctrl-C reaches the whole process group; the parent
  stops its workers).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from types import FrameType
from typing import Any

_Handler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None
"""What ``signal.signal`` installs and returns: a callable, ``SIG_DFL``/``SIG_IGN``, or None (not set from Python)."""

DEFERRED_SIGNALS = (signal.SIGINT, signal.SIGTERM)
"""The signals :class:`DeferredSignals` holds."""


def raise_interrupt(signum: int, frame: FrameType | None) -> None:
    """A signal handler that turns the signal into ``KeyboardInterrupt("signal N")``."""
    raise KeyboardInterrupt(f"signal {signum}")


class SigtermAsInterrupt:
    """Context manager: SIGTERM raises ``KeyboardInterrupt`` inside the block; the old handler is restored after.

    Only in the main thread (Python delivers signals there) and only where SIGTERM still has its default action:
    a handler the application installed itself is left alone, and nested blocks are no-ops.
    """

    __slots__ = ("_old",)

    def __init__(self) -> None:
        self._old: _Handler = None

    def __enter__(self) -> SigtermAsInterrupt:
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            self._old = signal.signal(signal.SIGTERM, raise_interrupt)
        return self

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
            self._old = None


class DeferredSignals:
    """Context manager: SIGINT and SIGTERM are blocked for the calling thread inside the block (POSIX
    ``pthread_sigmask``) and delivered when it ends. A no-op where the platform has no signal masks.

    The mask is per thread: a process-directed signal (``kill PID``, Ctrl-C) may be taken by another thread of the
    process that does not block it (a BLAS or torch worker thread), and Python then runs its handler in the main
    thread at once, inside the block. The recorder's processes keep one BLAS thread (``threads.pin_threads``), which
    leaves no such thread in the common case; the guarantee is not absolute."""

    __slots__ = ("_old",)
    enabled = hasattr(signal, "pthread_sigmask")

    def __enter__(self) -> None:
        self._old = signal.pthread_sigmask(signal.SIG_BLOCK, DEFERRED_SIGNALS) if self.enabled else None

    def __exit__(self, *exc: object) -> None:
        if self._old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self._old)


class StopFlag:
    """Context manager: inside the block SIGINT and SIGTERM set :attr:`reason` (the signal's name, e.g.
    ``"SIGTERM"``) instead of interrupting; a second SIGINT raises ``KeyboardInterrupt``. The old handlers are
    restored after. Outside the main thread (no handlers can be set there) the flag stays None."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.reason: str | None = None
        self._old: dict[int, _Handler] = {}

    def __enter__(self) -> StopFlag:
        for sig in self.SIGNALS:
            try:
                self._old[sig] = signal.signal(sig, self._handle)
            except ValueError:  # not the main thread
                pass
        return self

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.reason is not None and signum == signal.SIGINT:
            raise KeyboardInterrupt
        self.reason = signal.Signals(signum).name

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}


def ignore_interrupt() -> None:
    """Ignore SIGINT in this process: a worker, which its parent stops (Ctrl-C reaches the whole process group)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


__all__ = ["DEFERRED_SIGNALS", "DeferredSignals", "SigtermAsInterrupt", "StopFlag", "ignore_interrupt",
           "raise_interrupt"]
