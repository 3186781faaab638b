"""`isac-cosim evaluate` end to end on tiny, and its bad-input errors (needs SUMO)."""

from __future__ import annotations

import csv
import json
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
