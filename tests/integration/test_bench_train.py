"""``scripts/bench_train.py --quick`` runs and reports its figures (STYLE 8; needs SUMO)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from scenario_paths import REPO

pytestmark = pytest.mark.sumo


def test_bench_train_runs_quick(tmp_path):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / "bench_train.py"), "--quick", "--json", str(out)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    result = json.loads(out.read_text())
    assert {"env", "updates", "memory", "goals"} <= set(result)
    assert result["env"]["ratio_train_env"] > 0 and result["updates"]["100"]["ratio_cav"] > 0
    assert result["updates"]["16"]["critic_inputs_ours"] == result["updates"]["100"]["critic_inputs_ours"]
    assert result["memory"]["paper_total_gb"] > 0
