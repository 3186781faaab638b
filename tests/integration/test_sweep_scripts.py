"""The sweep throughput benchmark and the performance report run in --quick mode (needs SUMO)."""

from __future__ import annotations

import json
import re
import subprocess
import sys

import pytest

from scenario_paths import REPO

pytestmark = pytest.mark.sumo


def run_script(tmp_path, name, *args):
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / name), "--quick", *args], capture_output=True,
                          text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return proc


def test_bench_sweep_quick_reports_the_throughput_ratio(tmp_path):
    run_script(tmp_path, "bench_sweep.py", "--json", str(tmp_path / "b.json"))
    result = json.loads((tmp_path / "b.json").read_text())
    assert result["points"] == 4 and result["throughput_ratio_median"] > 0
    assert {r["workers"] for r in result["rounds"][0]["runs"]} == {1, 2}


def test_perf_report_quick_writes_the_page_tables_and_figures(tmp_path):
    page = tmp_path / "docs" / "performance.md"
    run_script(tmp_path, "perf_report.py", "--out", str(page), "--json", str(tmp_path / "p.json"))
    result = json.loads((tmp_path / "p.json").read_text())
    groups = {r["group"] for r in result["rows"]}
    assert groups == {"vehicles", "rsus", "resource_units"}
    for r in result["rows"]:
        assert r["cosim_ms_per_sim_s"] > r["bare_ms_per_sim_s"] > 0
        assert r["ratio_to_bare"] == pytest.approx(r["cosim_ms_per_sim_s"] / r["bare_ms_per_sim_s"], rel=1e-9)
    rsus = {r["value"]: r["rsus"] for r in result["rows"] if r["group"] == "rsus"}
    assert rsus == {1: 1, 4: 4}
    text = page.read_text()
    for group in groups:
        assert f"![perf_{group}](figures/performance/perf_{group}.png)" in text
        assert (page.parent / "figures" / "performance" / f"perf_{group}.png").stat().st_size > 10_000
    assert len(re.findall(r"^\| vehicles = \d+ \|", text, flags=re.M)) == 2
