"""Signals to a running ``isac-cosim run`` (SUMO, urban scenario): SIGINT and SIGTERM leave a complete indexed
log and ``"interrupted": true``; SIGKILL leaves a ``.part`` from which ``log recover`` restores every slot but
at most the last simulated second (``recording.flush_every_s`` = 1 s)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from recording_support import CLI, ENV, REPO, URBAN, cli

from isac_cosim.recording import RunLog
from isac_cosim.recording.replay import summarize

pytestmark = [pytest.mark.slow, pytest.mark.sumo]
GROWN_BYTES = 250_000
"""Signal once the .part holds a few flushed seconds (every flush writes one chunk)."""


def _wait_for_growth(proc: subprocess.Popen, part: Path, min_bytes: int = GROWN_BYTES, timeout: float = 120) -> int:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise AssertionError(f"the run ended before it was signalled: {proc.stderr.read()[-2000:]}")
        if part.exists() and part.stat().st_size >= min_bytes:
            return part.stat().st_size
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(f"{part} did not reach {min_bytes} bytes in {timeout} s")


def _check_complete(path: Path) -> dict:
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        counts: dict[int, int] = {}
        for _, ch, _ in reader.iter_messages(log_time_order=False):
            counts[ch.id] = counts.get(ch.id, 0) + 1
        assert counts == dict(summary.statistics.channel_message_counts)
        assert summary.chunk_indexes
        return {summary.channels[i].topic: n for i, n in counts.items()}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_sigint_and_sigterm_leave_a_complete_indexed_log(tmp_path, sig) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen([*CLI, "run", str(URBAN), "--duration", "30", "--out", str(out), "--quiet"],
                            env=ENV, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_growth(proc, out / "run.mcap.part")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err[-2000:]
    assert not (out / "run.mcap.part").exists()
    counts = _check_complete(out / "run.mcap")
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["interrupted"] is True and metrics["sim_seconds"] < 30
    # the short-term slots of the interrupted long-term slot are written at close (none if it had not begun)
    assert counts["/traffic/vehicles"] - 1 <= counts["/safety/metrics"] <= counts["/traffic/vehicles"]
    log = RunLog(out)
    assert log.complete and log.metadata["metrics"]["interrupted"] is True
    replayed = summarize(log)
    assert replayed["interrupted"] is True
    # the signal may land inside a slot, after the run counted it and before the recorder saw it: at most one
    # short-term slot (and the long-term slot it belongs to) may be missing from the log
    assert abs(replayed["sim_seconds"] - metrics["sim_seconds"]) <= 0.1 + 1e-9
    safety = log.columns("/safety/metrics")
    most_per_slot = int(np.bincount(safety["truth.msg"] * 10 + safety["truth_sub_slot"]).max())
    assert 0 <= metrics["instances"] - replayed["instances"] <= most_per_slot


PROGRESS_DRIVER = textwrap.dedent("""
    import os, sys
    from pathlib import Path
    from isac_cosim.config import load_config
    from isac_cosim import runner

    class Progress:
        '''Writes the start time of every long-term slot to a side file (before the recorder sees it).'''
        def __init__(self, path):
            self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        def on_long_slot(self, record):
            os.write(self.fd, f"{record.time_s!r}\\n".encode())
        def on_short_slot(self, record):
            pass

    out, progress = Path(sys.argv[1]), sys.argv[2]
    run = runner.prepare(sys.argv[3], load_config(None, []), None, None, 30.0)
    runner.execute(run, out, observers=[Progress(progress)])
""")


def test_sigkill_loses_at_most_the_last_simulated_second(tmp_path) -> None:
    out = tmp_path / "run"
    progress = tmp_path / "progress.txt"
    proc = subprocess.Popen([sys.executable, "-c", PROGRESS_DRIVER, str(out), str(progress), str(URBAN)],
                            env=ENV, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_growth(proc, out / "run.mcap.part")
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    reached_s = float(progress.read_text().split()[-1])
    part = out / "run.mcap.part"
    assert part.exists() and not (out / "run.mcap").exists() and not (out / "metrics.json").exists()
    before = part.read_bytes()
    r = cli("log", "recover", str(part), "-o", str(out / "run.mcap"))
    assert "recovered" in r.stdout and part.read_bytes() == before
    _check_complete(out / "run.mcap")
    log = RunLog(out)
    times = log.columns("/traffic/vehicles")["time_s"]
    dt = 0.1
    assert times[-1] >= reached_s - 1.0 - dt - 1e-9, (times[-1], reached_s)
    assert (abs(times[1:] - times[:-1] - dt) < 1e-6).all(), "no long-term slot is missing before the loss"
    slots = log.columns("/safety/metrics")
    assert slots["slot_sub_slot"].size >= 10 * (times.size - 1)
    replayed = summarize(log)
    assert replayed["interrupted"] is True and replayed["sim_seconds"] >= reached_s - times[0] - 1.0 - dt
