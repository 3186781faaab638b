"""A SUMO run's log replays, through the CLI, to the run's own ``metrics.json`` (every key but the wall time)."""

from __future__ import annotations

import json

import pytest
from recording_support import REPO, cli, same_metrics

from isac_cosim.recording import RunLog

pytestmark = [pytest.mark.slow, pytest.mark.sumo]


@pytest.mark.parametrize("policy,radio", [("nearest", "served"), ("none", "served"), ("nearest", "none")])
def test_the_tiny_run_replays_to_its_metrics_through_the_cli(tmp_path, policy: str, radio: str) -> None:
    out = tmp_path / "tiny"
    cli("run", str(REPO / "sumo_scenarios" / "tiny" / "tiny.sumocfg"), "--out", str(out), "--quiet",
        "--policy", policy, "--record-radio", radio)
    assert ("/radio/slot" in RunLog(out).channels) == (radio != "none")
    replayed = json.loads(cli("replay", str(out), "--json").stdout)
    metrics = json.loads((out / "metrics.json").read_text())
    assert same_metrics(replayed, metrics) == [] and metrics["interrupted"] is False
    table = cli("replay", str(out / "run.mcap")).stdout
    assert "CR ratio" in table and "simulated seconds" in table

