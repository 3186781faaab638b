"""`isac-cosim sweep` end to end on tiny: both backends give the same metrics, --resume after a kill skips the
finished points, a failing point does not stop the sweep, bad input is refused before any point runs (needs SUMO)."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from scenario_paths import TINY

pytestmark = pytest.mark.sumo

METRICS = ["cr_ratio", "ttc_mean_s", "ttc_p05_s", "crb_theta_mean_rad2", "crb_d_mean_m2", "delivery_ratio",
           "sum_rate_mbps", "items_delivered"]
GRID = {"name": "tiny_grid", "scenario": str(TINY), "set": {"time.duration_s": 5}, "seeds": 2,
        "policies": ["none", "nearest"], "metrics": METRICS, "plot": ["ttc_mean_s", "crb_theta_mean_rad2"],
        "axes": {"radio.n_antennas": [8, 16], "radio.rsu_power_dbm": [20, 26]}}


def sweep_cli(cwd, *args, **kw):
    return subprocess.run([sys.executable, "-m", "isac_cosim.cli", "sweep", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, **kw)


def write(path, data):
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def rows_of(out):
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def local_grid(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("grid")
    proc = sweep_cli(tmp, write(tmp / "grid.yaml", GRID), "--out", tmp / "local", "--workers", "2")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return tmp / "local", proc


def test_a_2x2_grid_with_2_policies_and_2_seeds_writes_every_row(local_grid):
    out, proc = local_grid
    rows = rows_of(out)
    assert len(rows) == 16 and {r["status"] for r in rows} == {"ok"}
    assert {(r["radio.n_antennas"], r["radio.rsu_power_dbm"], r["policy"], r["seed"]) for r in rows} == {
        (m, p, pol, s) for m in ("8", "16") for p in ("20", "26") for pol in ("none", "nearest") for s in ("0", "1")}
    for r in rows:
        metrics = json.loads((out / r["run_dir"] / "metrics.json").read_text())
        assert metrics["seed"] == int(r["seed"]) and metrics["policy"] == r["policy"]
        config = yaml.safe_load((out / r["run_dir"] / "config.yaml").read_text())
        assert config["radio"]["n_antennas"] == int(r["radio.n_antennas"])
        for m in METRICS:
            assert (r[m] == "" and metrics[m] is None) or float(r[m]) == pytest.approx(metrics[m], rel=1e-12)
    nearest = [r for r in rows if r["policy"] == "nearest"]
    assert all(float(r["items_delivered"]) > 0 for r in nearest), "the grid runs long enough to deliver reports"
    crb = {(r["radio.n_antennas"], r["radio.rsu_power_dbm"]): float(r["crb_theta_mean_rad2"]) for r in nearest
           if r["seed"] == "0"}
    assert crb[("16", "26")] < crb[("8", "20")], "more antennas and power give a smaller angle CRB"
    assert "16 ok, 0 failed" in proc.stderr


def test_the_ray_backend_gives_identical_metrics_for_identical_points(local_grid, tmp_path):
    pytest.importorskip("ray", reason="the 'distributed' extra (ray) is part of the dev extra")
    local, _ = local_grid
    proc = sweep_cli(tmp_path, write(tmp_path / "grid.yaml", GRID), "--out", tmp_path / "ray", "--workers", "2",
                     "--backend", "ray", timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    a = {r["point_id"]: r for r in rows_of(local)}
    b = {r["point_id"]: r for r in rows_of(tmp_path / "ray")}
    assert set(a) == set(b) and len(a) == 16
    for pid in a:
        assert [a[pid][m] for m in METRICS] == [b[pid][m] for m in METRICS], pid


def test_figures_of_the_grid_are_png_and_pdf(local_grid, tmp_path):
    out, _ = local_grid
    proc = subprocess.run([sys.executable, "-m", "isac_cosim.cli", "figures", str(out), "--out", str(tmp_path)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    for axis in ("radio_n_antennas", "radio_rsu_power_dbm"):
        for ext in ("png", "pdf"):
            assert (tmp_path / f"tiny_grid_main_{axis}.{ext}").stat().st_size > 10_000


def _children_of(out):
    ps = subprocess.run(["ps", "-eo", "pid,args"], capture_output=True, text=True).stdout
    return [line for line in ps.splitlines() if "isac_cosim.experiments.point" in line and str(out) in line]


def test_resume_after_a_kill_skips_the_finished_points(tmp_path):
    spec = {**GRID, "set": {"time.duration_s": 3}, "axes": {"radio.n_antennas": [8, 16]}}
    path = write(tmp_path / "grid.yaml", spec)
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "isac_cosim.cli", "sweep", str(path), "--out", str(out),
                             "--workers", "1"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)
    deadline = time.time() + 240
    while time.time() < deadline and len(list((out / "points").glob("*.json"))) < 3:
        time.sleep(0.1)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    finished = {p.stem: p.stat().st_mtime_ns for p in (out / "points").glob("*.json")}
    assert 3 <= len(finished) < 8, "killed part-way"
    time.sleep(1.0)
    assert not _children_of(out), "a killed sweep leaves no point running"
    # a point is recorded (its point file), then the tables are rewritten: the kill lands as soon as the third point
    # file exists, so the tables may lack that last point (the resume rebuilds them), but no earlier one
    in_tables = {r["point_id"] for r in rows_of(out)}
    assert in_tables <= set(finished)
    assert len(in_tables) >= len(finished) - 1, "the tables hold every point finished before the last one"
    run_mtimes = {r["point_id"]: os.stat(out / r["run_dir"] / "metrics.json").st_mtime_ns for r in rows_of(out)}

    resumed = sweep_cli(tmp_path, path, "--out", out, "--workers", "2", "--resume")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f"resume: {len(finished)} finished points skipped, {8 - len(finished)} to run" in resumed.stderr
    rows = rows_of(out)
    assert len(rows) == 8 and {r["status"] for r in rows} == {"ok"}
    for pid, mtime in finished.items():
        assert (out / "points" / f"{pid}.json").stat().st_mtime_ns == mtime, "a finished point is not run again"
    for r in rows:
        if r["point_id"] in run_mtimes:
            assert os.stat(out / r["run_dir"] / "metrics.json").st_mtime_ns == run_mtimes[r["point_id"]]

    again = sweep_cli(tmp_path, path, "--out", out)
    assert again.returncode == 2 and "holds a sweep already" in again.stderr and "--resume" in again.stderr


def test_a_failing_point_is_recorded_and_the_sweep_goes_on(tmp_path):
    spec = {"scenario": str(TINY), "set": {"time.duration_s": 2}, "seeds": 1, "policies": ["none"],
            "metrics": ["cr_ratio", "not_a_metric"], "axes": {"sumo": {"values": [
                {"value": "plain", "set": {"traffic.sumo_args": []}},
                {"value": "broken", "set": {"traffic.sumo_args": ["--no-such-sumo-option"]}}]}}}
    out = tmp_path / "out"
    proc = sweep_cli(tmp_path, write(tmp_path / "f.yaml", spec), "--out", out)
    assert proc.returncode == 1, proc.stderr
    rows = {r["sumo"]: r for r in rows_of(out)}
    assert rows["plain"]["status"] == "ok" and rows["plain"]["cr_ratio"] != ""
    assert rows["broken"]["status"] == "failed" and "SUMO refused to start" in rows["broken"]["error"]
    assert "warning: metric 'not_a_metric'" in proc.stderr
    assert "1 ok, 1 failed" in proc.stderr


@pytest.mark.parametrize("change, message", [
    ({"axes": {"radio.n_antenas": [8]}}, "axes.radio.n_antenas[0]: radio.n_antenas: unknown key"),
    ({"axes": {"radio.n_antennas": [8, "sixteen"]}}, "radio.n_antennas: expected an integer, got 'sixteen'"),
    ({"axes": {"radio.n_antennas": []}}, "axes.radio.n_antennas: empty axis"),
    ({"scenario": "missing.sumocfg"}, "scenario: missing.sumocfg not found"),
])
def test_bad_sweep_files_exit_2_before_any_point_runs(tmp_path, change, message):
    spec = {**GRID, **change}
    proc = sweep_cli(tmp_path, write(tmp_path / "bad.yaml", spec), "--out", tmp_path / "out")
    assert proc.returncode == 2 and message in proc.stderr, proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr
    assert not (tmp_path / "out").exists(), "nothing is run or written"


def test_the_ray_backend_without_ray_installed_is_refused_before_any_point_runs(tmp_path):
    shadow = tmp_path / "no_ray"
    shadow.mkdir()
    (shadow / "ray.py").write_text("raise ImportError('No module named ray')\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(shadow), os.environ.get("PYTHONPATH", "")])}
    proc = sweep_cli(tmp_path, write(tmp_path / "g.yaml", GRID), "--out", tmp_path / "out", "--backend", "ray",
                     env=env)
    assert proc.returncode == 2 and "--backend ray: Ray is not installed" in proc.stderr
    assert "pip install 'isac-cosim[distributed]'" in proc.stderr and not (tmp_path / "out").exists()
