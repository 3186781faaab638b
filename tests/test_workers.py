"""``isac_cosim/workers.py``: the pipe protocol of a worker process (the traffic and the training workers use it)."""

from __future__ import annotations

import functools

import pytest

from isac_cosim import workers


class Counter:
    """A worker target: it adds, and fails where asked to (when built, or in ``boom``)."""

    def __init__(self, start: int = 0, fail: bool = False) -> None:
        if fail:
            raise ValueError("cannot build")
        self.total = start

    def add(self, n: int) -> int:
        self.total += n
        return self.total

    def boom(self) -> None:
        raise KeyError("boom")

    def close(self) -> None:
        self.total = -1


def _entry(build, stop_on_error, conn) -> None:
    workers.serve(conn, build, hello=lambda c: ("ready", c.total), error=lambda exc: repr(exc),
                  stop_on_error=stop_on_error)


def _ask(conn, method: str, *args):
    conn.send((method, args))
    return conn.recv()


def test_commands_are_answered_in_order_and_a_failed_one_does_not_stop_the_worker():
    proc, conn = workers.start(_entry, functools.partial(Counter, 5), False)
    try:
        assert conn.recv() == ("ok", ("ready", 5))
        assert _ask(conn, "add", 2) == ("ok", 7)
        assert _ask(conn, "boom") == ("error", "KeyError('boom')")
        assert _ask(conn, "add", 1) == ("ok", 8)
        conn.send((workers.CLOSE, ()))
        proc.join(timeout=30)
        assert proc.exitcode == 0
    finally:
        proc.kill()


def test_a_failed_build_is_the_first_answer_and_stop_on_error_ends_the_loop():
    proc, conn = workers.start(_entry, functools.partial(Counter, fail=True), False)
    assert conn.recv() == ("error", "ValueError('cannot build')")
    proc.join(timeout=30)
    assert proc.exitcode == 0
    proc, conn = workers.start(_entry, Counter, True)
    assert conn.recv() == ("ok", ("ready", 0))
    assert _ask(conn, "boom") == ("error", "KeyError('boom')")
    with pytest.raises(EOFError):
        conn.recv()
    proc.join(timeout=30)
    assert proc.exitcode == 0
