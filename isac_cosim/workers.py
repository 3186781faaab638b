"""A child process that owns one object and answers commands over a pipe (bottom layer).

libsumo holds one simulation per process, so a second simulation in the same process (``traffic.remote``) and the
training workers (``agents.training.envpool``) each live in a child process started with ``spawn``. Both speak the
same protocol, served by :func:`serve`:

* the parent sends ``(method, args)``; the child answers ``("ok", getattr(target, method)(*args))`` or
  ``("error", payload)``; ``("close", ())`` ends the loop, as does the parent's end of the pipe closing;
* the first answer, before any command, is ``("ok", hello(target))`` once the target is built, or
  ``("error", payload)`` if building it failed;
* the target is closed (``target.close()``) and the pipe too when the loop ends, however it ends.

The child ignores SIGINT (Ctrl-C reaches the whole process group; the parent stops its workers).
"""

from __future__ import annotations

import multiprocessing as mp
from collections.abc import Callable
from multiprocessing.connection import Connection
from multiprocessing.process import BaseProcess
from typing import Any

from isac_cosim.signals import ignore_interrupt

CLOSE = "close"
"""The command that ends the loop."""


def start(target: Callable[..., None], *args: Any) -> tuple[BaseProcess, Connection]:
    """Start ``target(*args, conn)`` in a daemon child process (``spawn``); returns it and the parent's end of the
    pipe (the child's end is closed here, so the parent sees EOF when the child dies)."""
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=target, args=(*args, child), daemon=True)
    proc.start()
    child.close()
    return proc, parent


def serve(conn: Connection, build: Callable[[], Any], *, hello: Callable[[Any], Any],
          error: Callable[[Exception], Any] = lambda exc: exc, stop_on_error: bool = False) -> None:
    """The child's loop (module docstring). ``error`` turns an exception into the payload of its ``("error", …)``
    answer (default: the exception itself, raised again by the parent); with ``stop_on_error`` a failed command
    ends the loop after its answer, else the loop goes on."""
    ignore_interrupt()
    target = None
    try:
        try:
            target = build()
            conn.send(("ok", hello(target)))
            while True:
                method, args = conn.recv()
                if method == CLOSE:
                    break
                try:
                    conn.send(("ok", getattr(target, method)(*args)))
                except Exception as exc:  # answered; the parent raises it there
                    if stop_on_error:
                        raise
                    conn.send(("error", error(exc)))
        except EOFError:
            pass
        except Exception as exc:  # building the target failed, or a failed command stops the loop
            try:
                conn.send(("error", error(exc)))
            except (BrokenPipeError, OSError):
                pass
    finally:
        if target is not None:
            target.close()
        conn.close()


__all__ = ["CLOSE", "serve", "start"]
