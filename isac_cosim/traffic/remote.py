"""A traffic backend that runs the libsumo backend in a child process.

libsumo holds one simulation per process. When a second simulation is needed in the same process (two
environments side by side, e.g. PettingZoo's ``parallel_seed_test``), :class:`ProcessBackend` starts a worker
process (``spawn``) that owns its own libsumo and forwards ``start``/``step``/``apply``/``finished``/``close``;
snapshots come back pickled. It costs a pipe round trip per step, so the in-process backend stays the default.
"""

from __future__ import annotations

import multiprocessing as mp
from typing import Any, Callable, Sequence

import numpy as np

from isac_cosim.traffic.snapshot import TrafficSnapshot


def _serve(conn, factory: Callable[[], Any]) -> None:  # noqa: ANN001 - multiprocessing Connection
    backend = None
    try:
        backend = factory()
        conn.send(("ok", (backend.step_length_s, backend.lateral_enabled)))
        while True:
            method, args = conn.recv()
            if method == "close":
                break
            try:
                conn.send(("ok", getattr(backend, method)(*args)))
            except Exception as exc:  # forwarded to the parent, raised there
                conn.send(("error", exc))
    except EOFError:
        pass
    finally:
        if backend is not None:
            backend.close()
        conn.close()


class ProcessBackend:
    """TrafficBackend proxy: the backend built by ``factory`` lives in a child process."""

    def __init__(self, factory: Callable[[], Any]) -> None:
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, factory), daemon=True)
        self._proc.start()
        child.close()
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
        return self._call("start")

    def step(self) -> TrafficSnapshot:
        return self._call("step")

    def apply(self, vehicle_ids: Sequence[str], speed_mps: np.ndarray, lateral_shift_m: np.ndarray) -> None:
        self._call("apply", list(vehicle_ids), np.asarray(speed_mps), np.asarray(lateral_shift_m))

    def finished(self) -> bool:
        return self._call("finished")

    def close(self) -> None:
        if self._proc is not None and self._proc.is_alive():
            try:
                self._conn.send(("close", ()))
            except (BrokenPipeError, OSError):
                pass
            self._proc.join(timeout=10)
            if self._proc.is_alive():
                self._proc.kill()
        self._proc = None
