"""Every script and scenario generator runs (STYLE 8): the benchmarks in --quick mode, the generators into a
temporary folder, where they must reproduce the bundled files (needs SUMO)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from scenario_paths import REPO

pytestmark = pytest.mark.sumo


@pytest.mark.parametrize("script, keys", [
    ("bench_traffic.py", {"bare_step_ms_median", "step_with_snapshot_and_actuation_ms_median", "ratio"}),
    ("bench_radio.py", {"cases"}),
    ("bench_cosim.py", {"realtime_factor", "ratio_to_bare_sumo", "components_ms", "recording"}),
    ("bench_env.py", {"pettingzoo_ratio", "torchrl_ratio"}),
    ("bench_voi.py", {"new_over_old", "selected", "bound_bits", "estimate_at_or_below_its_bound"}),
])
def test_benchmark_scripts_run_quick(tmp_path, script, keys):
    out = tmp_path / "bench.json"
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / script), "--quick", "--json", str(out)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert keys <= set(json.loads(out.read_text()))


def _strip_comments(text: str) -> list[str]:
    return [line for line in text.splitlines()
            if not line.lstrip().startswith(("<!--", "-->")) and "generated on" not in line]


@pytest.mark.parametrize("scenario", ["tiny", "urban_4lane"])
def test_scenario_generators_reproduce_the_bundled_files(tmp_path, scenario):
    src = REPO / "sumo_scenarios" / scenario
    shutil.copy(src / "generate.py", tmp_path / "generate.py")
    proc = subprocess.run([sys.executable, str(tmp_path / "generate.py")], capture_output=True, text=True,
                          cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr
    produced = {p.name for p in tmp_path.iterdir() if p.suffix in (".xml", ".sumocfg")}
    bundled = {p.name for p in src.iterdir() if p.suffix in (".xml", ".sumocfg")}
    assert produced == bundled
    for name in sorted(bundled):
        assert _strip_comments((tmp_path / name).read_text()) == _strip_comments((src / name).read_text()), name


def test_inspect_checkpoint_reports_every_head_and_refuses_a_mismatch(tmp_path):
    from agents.checkpoint import random_checkpoint
    from isac_cosim.config import load_config
    from isac_cosim.env.core import EnvCore

    tiny = REPO / "sumo_scenarios" / "tiny" / "tiny.sumocfg"
    layout = EnvCore(tiny, load_config(None, ["time.duration_s=3"])).layout
    ckpt = random_checkpoint(tmp_path / "actor.pt", layout)
    cmd = [sys.executable, str(REPO / "scripts" / "inspect_checkpoint.py"), str(ckpt), "--scenario", str(tiny),
           "--slots", "12"]
    proc = subprocess.run([*cmd, "--config", ""], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    heads = [line for line in proc.stdout.splitlines() if line.strip().startswith(("cav a", "rsu a"))]
    assert len(heads) == layout.cav_act_dim + layout.rsu_act_dim and "|a| > 0.9" in heads[0]
    bad = tmp_path / "other.yaml"
    bad.write_text("agents:\n  n_candidates: 3\n")
    proc = subprocess.run([*cmd, "--config", str(bad)], capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert proc.returncode == 2 and "checkpoint cav_obs_dim" in proc.stderr and "Traceback" not in proc.stderr
