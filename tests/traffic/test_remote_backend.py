"""``traffic/remote.py``: a backend in a child process behaves exactly like the same backend in this one."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from isac_cosim.traffic.fake import FakeBackend, FakeVehicle
from isac_cosim.traffic.remote import ProcessBackend


def make_fake(road_m: float = 200.0) -> FakeBackend:
    return FakeBackend([FakeVehicle("h", False, x_m=20.0, speed_mps=8.0), FakeVehicle("c", True, x_m=0.0),
                        FakeVehicle("late", False, depart_s=0.3, x_m=0.0, lane=1)], road_m=road_m)


def drive(backend, steps: int = 30):
    snaps = [backend.start()]
    for k in range(steps):
        backend.apply(["c"], np.array([10.0 + 0.1 * k]), np.array([0.05]))
        snaps.append(backend.step())
    return snaps


def test_process_backend_forwards_every_call_and_returns_the_same_snapshots():
    local = drive(make_fake())
    remote_backend = ProcessBackend(functools.partial(make_fake))
    try:
        assert remote_backend.step_length_s == 0.1 and remote_backend.lateral_enabled
        remote = drive(remote_backend)
        assert not remote_backend.finished()
    finally:
        remote_backend.close()
    assert len(remote) == len(local)
    for a, b in zip(local, remote):
        assert a.time_s == b.time_s and a.ids.tolist() == b.ids.tolist()
        np.testing.assert_array_equal(a.pos_m, b.pos_m)
        np.testing.assert_array_equal(a.speed_mps, b.speed_mps)
        assert a.events == b.events
    assert "late" in remote[-1].ids.tolist() and remote[3].events.departed == ("late",)


def test_an_error_in_the_child_is_raised_in_the_parent_and_close_is_idempotent():
    backend = ProcessBackend(functools.partial(make_fake))
    try:
        backend.start()
        with pytest.raises(TypeError):
            backend.apply(["c"], None, None)  # the child's zip(None) fails there and is forwarded
        backend.step()  # the child survives the error
    finally:
        backend.close()
        backend.close()
