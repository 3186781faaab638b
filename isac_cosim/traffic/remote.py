"""A traffic backend that runs the libsumo backend in a child process.

libsumo holds one simulation per process. When a second simulation is needed in the same process (two
environments side by side, e.g. PettingZoo's ``parallel_seed_test``), :class:`ProcessBackend` starts a worker
process (``spawn``) that owns its own libsumo and forwards ``start``/``step``/``apply``/``finished``/``close``
(:mod:`isac_cosim.workers`: an exception in the child is raised again in the parent); snapshots come back pickled.
It costs a pipe round trip per step, so the in-process backend stays the default.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from isac_cosim import workers
from isac_cosim.traffic.snapshot import TrafficSnapshot


def _hello(backend: Any) -> tuple[float, bool]:
    return backend.step_length_s, backend.lateral_enabled


def _serve(factory: Callable[[], Any], conn: Connection) -> None:
    workers.serve(conn, factory, hello=_hello)


class ProcessBackend:
    """TrafficBackend proxy: the backend built by ``factory`` lives in a child process."""

    def __init__(self, factory: Callable[[], Any]) -> None:
        self._proc, self._conn = workers.start(_serve, factory)
        status, payload = self._conn.recv()
        if status != "ok":
            raise payload
        self.step_length_s, self.lateral_enabled = payload

    def _call(self, method: str, *args: Any) -> Any:
        self._conn.send((method, args))
        status, payload = self._conn.recv()
        if status == "error":
            raise payload
        return payload

    def start(self) -> TrafficSnapshot:
        """The child's :meth:`TrafficBackend.start`: start SUMO there and return the first snapshot."""
        return self._call("start")

    def step(self) -> TrafficSnapshot:
        """The child's :meth:`TrafficBackend.step`: one long-term slot, the new snapshot."""
        return self._call("step")

    def apply(self, vehicle_ids: Sequence[str], speed_mps: np.ndarray, lateral_shift_m: np.ndarray) -> None:
        """The child's :meth:`TrafficBackend.apply`: the CAVs' target speeds (n,) [m/s] and lateral shifts (n,)
        [m] for the next step."""
        self._call("apply", list(vehicle_ids), np.asarray(speed_mps), np.asarray(lateral_shift_m))

    def finished(self) -> bool:
        """The child's :meth:`TrafficBackend.finished`."""
        return self._call("finished")

    def close(self) -> None:
        """Ask the child to close SUMO and exit, and join it (killed after 10 s); idempotent."""
        if self._proc is not None and self._proc.is_alive():
            try:
                self._conn.send((workers.CLOSE, ()))
            except (BrokenPipeError, OSError):
                pass
            self._proc.join(timeout=10)
            if self._proc.is_alive():
                self._proc.kill()
        self._proc = None  # type: ignore[assignment]  # closed: the handle is dropped
