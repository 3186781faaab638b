"""Signal handling shared by the runner and the recorder (bottom layer: imports nothing from ``isac_cosim``).

* :class:`SigtermAsInterrupt`: inside the block, SIGTERM raises ``KeyboardInterrupt``, so ``kill PID`` shuts a
  run down as cleanly as Ctrl-C (``finally`` blocks run, the log is finished and indexed). Without it Python
  dies on SIGTERM without running any ``finally`` (research note mcap-logging-study §3).
* :class:`DeferredSignals`: SIGINT and SIGTERM are held while the block runs and delivered right after it, so
  the ``KeyboardInterrupt`` cannot land in the middle of a write (e.g. inside the mcap ``Writer``, leaving a torn
  record in its open chunk). Costs two ``pthread_sigmask`` calls per block.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType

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
        self._old: object = None

    def __enter__(self) -> SigtermAsInterrupt:
        if threading.current_thread() is threading.main_thread() and \
                signal.getsignal(signal.SIGTERM) is signal.SIG_DFL:
            self._old = signal.signal(signal.SIGTERM, raise_interrupt)
        return self

    def __exit__(self, *exc: object) -> bool:
        if self._old is not None:
            signal.signal(signal.SIGTERM, self._old)
            self._old = None
        return False


class DeferredSignals:
    """Context manager: SIGINT and SIGTERM are blocked for the calling thread inside the block (POSIX
    ``pthread_sigmask``) and delivered when it ends. A no-op where the platform has no signal masks."""

    __slots__ = ("_old",)
    enabled = hasattr(signal, "pthread_sigmask")

    def __enter__(self) -> None:
        self._old = signal.pthread_sigmask(signal.SIG_BLOCK, DEFERRED_SIGNALS) if self.enabled else None

    def __exit__(self, *exc: object) -> bool:
        if self._old is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, self._old)
        return False


__all__ = ["DEFERRED_SIGNALS", "DeferredSignals", "SigtermAsInterrupt", "raise_interrupt"]
