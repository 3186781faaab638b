"""`isac-cosim evaluate` end to end on tiny, and its bad-input errors (needs SUMO)."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys

import pytest

from scenario_paths import TINY

pytestmark = pytest.mark.sumo


def evaluate(tmp_path, *args):
    return subprocess.run([sys.executable, "-m", "isac_cosim.cli", "evaluate", "--scenario", str(TINY), *args],
                          capture_output=True, text=True, cwd=tmp_path)


def test_evaluate_writes_results_with_intervals(tmp_path):
    out = tmp_path / "ev"
    proc = evaluate(tmp_path, "--policies", "none,nearest", "--seeds", "2", "--duration", "4", "--out", str(out),
                    "--jobs", "2")
    assert proc.returncode == 0, proc.stderr
    rows = list(csv.DictReader(open(out / "results.csv")))
    assert [r["policy"] for r in rows] == ["none", "nearest"] and rows[0]["seeds"] == "2"
    data = json.loads((out / "results.json").read_text())
    assert set(data["policies"]) == {"none", "nearest"} and data["paired_reference"] == "none"
    for policy in ("none", "nearest"):
        runs = data["runs"][policy]
        assert [r["seed"] for r in runs] == [0, 1]
        values = [r["cr_ratio"] for r in runs]
        assert data["policies"][policy]["cr_ratio"]["mean"] == pytest.approx(sum(values) / 2)
    assert (out / "results.png").stat().st_size > 10_000
    assert len(list((out / "runs").glob("*/metrics.json"))) == 4
    assert "paired difference to none" in proc.stdout

    # --resume reuses the four finished runs (their metrics.json stay untouched), reruns the one marked
    # interrupted, runs only the added policy, and pairs it with the earlier runs
    stamps = {p: p.stat().st_mtime_ns for p in (out / "runs").glob("*/metrics.json")}
    cut = out / "runs" / "nearest-seed1" / "metrics.json"
    cut.write_text(json.dumps({**json.loads(cut.read_text()), "interrupted": True}))
    del stamps[cut]
    older = out / "runs" / "none-seed0" / "config.yaml"  # written before a key was added to the schema
    older.write_text("\n".join(line for line in older.read_text().splitlines() if "action_penalty" not in line))
    assert "action_penalty" not in older.read_text()
    proc = evaluate(tmp_path, "--policies", "none,nearest,ttc", "--seeds", "2", "--duration", "4", "--out",
                    str(out), "--jobs", "2", "--resume")
    assert proc.returncode == 0, proc.stderr
    assert {p: p.stat().st_mtime_ns for p in stamps} == stamps
    assert not json.loads(cut.read_text())["interrupted"]
    assert len(list((out / "runs").glob("*/metrics.json"))) == 6
    again = json.loads((out / "results.json").read_text())
    assert again["runs"]["none"] == data["runs"]["none"] and set(again["paired_differences"]) == {"nearest", "ttc"}
    assert again["runs"]["nearest"][1]["cr_ratio"] == data["runs"]["nearest"][1]["cr_ratio"], "same seed, same run"
    # a different duration or configuration is a different run: nothing is reused
    from isac_cosim.config import load_config
    from isac_cosim.experiments.evaluate import evaluation_points
    from isac_cosim.experiments.executor import finished_run

    def point(duration_s=4.0, overrides=()):
        return evaluation_points(str(TINY), ["none"], [0], load_config(None, list(overrides)), out,
                                 duration_s=duration_s)[0]

    assert finished_run(point()) is not None
    assert finished_run(point(duration_s=5.0)) is None
    assert finished_run(point(overrides=["radio.n_symbols=7"])) is None


@pytest.mark.parametrize("policies, message", [("none,magic", "unknown policy 'magic'"),
                                               ("ckpt:missing.pt", "missing.pt: checkpoint not found")])
def test_evaluate_rejects_bad_policies(tmp_path, policies, message):
    proc = evaluate(tmp_path, "--policies", policies, "--out", str(tmp_path / "o"))
    assert proc.returncode == 2 and message in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists(), "nothing is run or written before the input is valid"


def test_checkpoint_policies_run_and_mismatches_are_rejected(tmp_path):
    from agents.checkpoint import random_checkpoint
    from isac_cosim.config import load_config
    from isac_cosim.env.core import EnvCore

    layout = EnvCore(TINY, load_config(None, ["time.duration_s=3"])).layout
    ckpt = random_checkpoint(tmp_path / "actor.pt", layout)
    proc = evaluate(tmp_path, "--policies", f"none,ckpt:{ckpt}", "--seeds", "1", "--duration", "3", "--out",
                    str(tmp_path / "ok"), "--jobs", "1")
    assert proc.returncode == 0, proc.stderr
    proc = evaluate(tmp_path, "--policies", f"ckpt:{ckpt}", "--set", "agents.n_candidates=3", "--out",
                    str(tmp_path / "bad"))
    assert proc.returncode == 2 and "checkpoint cav_obs_dim" in proc.stderr


FAILING_RUN = '''
import os

if os.environ.get("ISAC_TEST_FAIL_RUN"):
    from isac_cosim import runner

    _execute = runner.execute

    def execute(run, out_dir, **kw):
        if out_dir.name == os.environ["ISAC_TEST_FAIL_RUN"]:
            raise RuntimeError("injected failure")
        return _execute(run, out_dir, **kw)

    runner.execute = execute
'''


def test_a_run_that_raises_is_recorded_and_the_others_finish(tmp_path):
    """A real run's exception in its child process: recorded with its traceback, the other run finishes, exit 1."""
    shadow = tmp_path / "inject"
    shadow.mkdir()
    (shadow / "sitecustomize.py").write_text(FAILING_RUN)
    env = {**os.environ, "ISAC_TEST_FAIL_RUN": "nearest-seed0",
           "PYTHONPATH": os.pathsep.join([str(shadow), os.environ.get("PYTHONPATH", "")])}
    out = tmp_path / "ev"
    proc = subprocess.run([sys.executable, "-m", "isac_cosim.cli", "evaluate", "--scenario", str(TINY), "--policies",
                           "none,nearest", "--seeds", "1", "--duration", "2", "--out", str(out), "--jobs", "2"],
                          capture_output=True, text=True, cwd=tmp_path, env=env)
    assert proc.returncode == 1, proc.stderr
    assert "RuntimeError: injected failure" in proc.stderr and "1 ok, 1 failed" in proc.stderr
    data = json.loads((out / "results.json").read_text())
    assert [(f["policy"], f["seed"], f["error"]) for f in data["failed_runs"]] == [
        ("nearest", 0, "RuntimeError: injected failure")]
    assert [r["seed"] for r in data["runs"]["none"]] == [0] and data["runs"]["nearest"] == []
    assert "injected failure" in (out / "runs" / "nearest-seed0" / "error.txt").read_text()
