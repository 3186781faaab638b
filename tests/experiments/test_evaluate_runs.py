"""``isac-cosim evaluate`` on the sweep's executor: a failed run is recorded, the others finish, the command exits 1,
and ``--resume`` reruns only the failed run (the backend is faked: no SUMO run, a few seconds)."""

from __future__ import annotations

import csv
import json

import pytest

from isac_cosim.cli import main
from isac_cosim.experiments import backends
from isac_cosim.experiments.evaluate import METRICS
from scenario_paths import TINY


def fake_metrics(task: dict) -> dict:
    """Metrics as a run writes them: every statistic of ``METRICS`` (seed-dependent), policy and seed."""
    base = 1.0 + task["seed"] + (0.5 if task["policy"] == "nearest" else 0.0)
    return {**{m: base for m in METRICS}, "policy": task["policy"], "seed": task["seed"], "interrupted": False}


def fake_backend(fail: set[tuple[str, int]], started: list[tuple[str, int]]):
    """A stand-in for ``backends.run_local``: every task gets a result at once, ``failed`` (with an error, as
    ``point.execute_point`` reports an exception) for the (policy, seed) in ``fail``."""

    def run_local(tasks, workers, on_result, poll_s=0.05):
        for task in tasks:
            started.append((task["policy"], task["seed"]))
            if (task["policy"], task["seed"]) in fail:
                result = {"point_id": task["point_id"], "status": "failed", "error": "RuntimeError: injected",
                          "metrics": {}, "wall_s": 0.1, "host": "test"}
            else:
                result = {"point_id": task["point_id"], "status": "ok", "error": None, "metrics": fake_metrics(task),
                          "wall_s": 0.1, "host": "test"}
            on_result(task, result)

    return run_local


def evaluate_cli(out, *extra: str) -> int:
    return main(["evaluate", "--scenario", str(TINY), "--policies", "none,nearest", "--seeds", "2", "--duration",
                 "4", "--out", str(out), "--jobs", "2", *extra])


def test_a_failed_run_is_recorded_the_others_finish_and_evaluate_exits_1(tmp_path, monkeypatch, capsys):
    out = tmp_path / "ev"
    started: list[tuple[str, int]] = []
    monkeypatch.setattr(backends, "run_local", fake_backend({("nearest", 1)}, started))
    assert evaluate_cli(out) == 1
    assert sorted(started) == [("nearest", 0), ("nearest", 1), ("none", 0), ("none", 1)], "every run was started"
    err = capsys.readouterr().err
    assert "failed" in err and "nearest-seed1" in err and "RuntimeError: injected" in err
    assert "3 ok, 1 failed" in err

    data = json.loads((out / "results.json").read_text())
    assert data["failed_runs"] == [{"policy": "nearest", "seed": 1, "run_dir": str(out / "runs" / "nearest-seed1"),
                                    "error": "RuntimeError: injected"}]
    assert [r["seed"] for r in data["runs"]["none"]] == [0, 1] and [r["seed"] for r in data["runs"]["nearest"]] == [0]
    assert data["policies"]["none"]["cr_ratio"] == {"mean": 1.5, "ci95": pytest.approx(6.353, abs=1e-3), "n": 2}
    assert data["paired_differences"]["nearest"]["cr_ratio"]["mean"] == pytest.approx(0.5), "paired on seed 0 only"
    assert data["paired_differences"]["nearest"]["cr_ratio"]["n"] == 1
    rows = {r["policy"]: r for r in csv.DictReader(open(out / "results.csv"))}
    assert rows["none"]["seeds"] == "2" and rows["nearest"]["seeds"] == "1"
    md = (out / "results.md").read_text()
    assert "Failed runs (not in the tables): 1" in md and "`nearest` seed 1: RuntimeError: injected" in md
    points = [json.loads(p.read_text()) for p in (out / "points").glob("*.json")]
    assert sorted(p["status"] for p in points) == ["failed", "ok", "ok", "ok"], "each run has its point file"

    # --resume reruns the failed run alone; with it finished the evaluation is complete and exits 0
    started.clear()
    monkeypatch.setattr(backends, "run_local", fake_backend(set(), started))
    assert evaluate_cli(out, "--resume") == 0
    assert started == [("nearest", 1)]
    assert "resume: 3 finished runs reused, 1 to run" in capsys.readouterr().err
    again = json.loads((out / "results.json").read_text())
    assert "failed_runs" not in again and [r["seed"] for r in again["runs"]["nearest"]] == [0, 1]
    assert again["paired_differences"]["nearest"]["cr_ratio"]["n"] == 2
