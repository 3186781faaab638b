"""`isac-cosim run` end to end: run directory, determinism, any user scenario, one-line errors (needs SUMO)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from isac_cosim.cli import main
from scenario_paths import TINY

pytestmark = pytest.mark.sumo


def run_cli(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_run_writes_the_run_directory(tmp_path, capsys):
    out = tmp_path / "run"
    code, _, err = run_cli(["run", str(TINY), "--duration", "6", "--out", str(out), "--quiet", "--no-record",
                            "--policy", "nearest"], capsys)
    assert code == 0, err
    assert {p.name for p in out.iterdir()} >= {"config.yaml", "manifest.json", "metrics.json"}
    metrics = json.loads((out / "metrics.json").read_text())
    for key in ("cr_ratio", "ttc_mean_s", "ttc_p05_s", "tet_s_per_veh_h", "collisions", "vehicles_seen",
                "cavs_seen", "hdvs_seen", "sim_seconds", "wall_seconds", "delivery_ratio", "crb_theta_mean_rad2",
                "crb_d_mean_m2", "voi_selected_mean_bits"):
        assert key in metrics
    assert metrics["sim_seconds"] == pytest.approx(6.0)
    assert metrics["cavs_seen"] + metrics["hdvs_seen"] + metrics["others_seen"] == metrics["vehicles_seen"] > 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["seed"] == 0 and manifest["version"]
    assert set(Path(p).name for p in manifest["inputs"]) == {"tiny.sumocfg", "tiny.net.xml", "tiny.rou.xml",
                                                              "rsus.add.xml"}
    assert all(len(h) == 64 for h in manifest["inputs"].values())
    assert "run summary" in err


def test_same_seed_same_metrics_and_resolved_config_reruns(tmp_path, capsys):
    args = ["run", str(TINY), "--duration", "5", "--quiet", "--no-record", "--seed", "4", "--policy", "voi"]
    assert run_cli(args + ["--out", str(tmp_path / "a")], capsys)[0] == 0
    assert run_cli(args + ["--out", str(tmp_path / "b")], capsys)[0] == 0
    again = ["run", str(TINY), "--config", str(tmp_path / "a" / "config.yaml"), "--duration", "5", "--quiet",
             "--no-record", "--policy", "voi", "--out", str(tmp_path / "c")]
    assert run_cli(again, capsys)[0] == 0
    m = [json.loads((tmp_path / d / "metrics.json").read_text()) for d in "abc"]
    for x in m:
        x.pop("wall_seconds")
    assert m[0] == m[1] == m[2]


GRID_TRIPS = """<routes>
    <vType id="car" vClass="passenger"/>
    <vType id="truck" vClass="truck" length="12"/>
    <vType id="bus" vClass="bus" length="14"/>
    {trips}
</routes>
"""


def test_any_user_scenario_runs_with_defaults(tmp_path):
    """A grid with junctions, three vehicle classes, Δ = 0.5 s, no RSUs, no CAV marks."""
    import sumolib

    net = tmp_path / "grid.net.xml"
    subprocess.run([sumolib.checkBinary("netgenerate"), "--grid", "--grid.number", "3", "--grid.length", "200",
                    "--default.lanenumber", "2", "--output-file", str(net), "--no-turnarounds", "true"],
                   check=True, capture_output=True)
    edges = [e.getID() for e in sumolib.net.readNet(str(net)).getEdges()]
    trips = []
    for i in range(30):
        vt = ("car", "truck", "bus")[i % 3]
        trips.append(f'<trip id="t{i}" type="{vt}" depart="{i * 0.5:.1f}" from="{edges[i % len(edges)]}" '
                     f'to="{edges[(i * 7 + 3) % len(edges)]}"/>')
    rou = tmp_path / "grid.rou.xml"
    rou.write_text(GRID_TRIPS.format(trips="\n    ".join(trips)))
    cfg = tmp_path / "grid.sumocfg"
    cfg.write_text("""<configuration><input><net-file value="grid.net.xml"/><route-files value="grid.rou.xml"/>
        </input><time><begin value="0"/><end value="40"/><step-length value="0.5"/></time></configuration>""")
    proc = subprocess.run([sys.executable, "-m", "isac_cosim.cli", "run", str(cfg), "--duration", "20",
                           "--out", str(tmp_path / "out"), "--quiet", "--no-record"],
                          capture_output=True, text=True, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "placed" in proc.stderr and "busiest" in proc.stderr, "auto RSUs are announced"
    assert "traffic.cav_share" in proc.stderr, "the random CAV draw is announced"
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["sim_seconds"] == pytest.approx(20.0)
    assert metrics["cavs_seen"] > 0 and metrics["hdvs_seen"] > 0 and metrics["rsus"] >= 1
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["long_slot_s"] == 0.5


def errors_cases(tmp_path):
    bad_xml = tmp_path / "bad.sumocfg"
    bad_xml.write_text("<configuration><input>")
    no_net = tmp_path / "nonet.sumocfg"
    no_net.write_text("<configuration><input><route-files value='a.rou.xml'/></input></configuration>")
    unknown = tmp_path / "unknown.yaml"
    unknown.write_text("radio:\n  antennas: 4\n")
    bad_value = tmp_path / "bad_value.yaml"
    bad_value.write_text("radio:\n  n_antennas: -4\n")
    empty = tmp_path / "empty.rou.xml"
    empty.write_text("<routes/>")
    no_rsus = tmp_path / "no_rsus.yaml"
    no_rsus.write_text("traffic:\n  rsu_mode: yaml\n")
    neg_dl = tmp_path / "neg.yaml"
    neg_dl.write_text("voi:\n  threshold_bits: -1\n")
    t0 = tmp_path / "t0.yaml"
    t0.write_text("time:\n  short_slots: 0\n")
    return [
        ([str(tmp_path / "missing.sumocfg")], "missing.sumocfg: SUMO configuration not found"),
        ([str(bad_xml)], "bad.sumocfg: malformed XML"),
        ([str(no_net)], "no <net-file>"),
        ([str(TINY), "--config", str(unknown)], "unknown.yaml: radio.antennas: unknown key"),
        ([str(TINY), "--config", str(bad_value)], "radio.n_antennas: expected a positive integer, got -4"),
        ([str(TINY), "--route-files", str(empty)], "empty demand"),
        ([str(TINY), "--config", str(no_rsus)], "zero RSUs"),
        ([str(TINY), "--config", str(neg_dl)], "voi.threshold_bits: expected a non-negative number, got -1"),
        ([str(TINY), "--config", str(t0)], "time.short_slots: expected a positive integer, got 0"),
        ([str(TINY), "--policy", "magic"], "unknown policy 'magic'"),
        ([str(TINY), "--set", "control.request_budget=-1"],
         "control.request_budget: expected a positive integer or 'auto', got -1"),
        ([str(TINY), "--set", "voi.target=truth"], "voi.target: expected one of"),
        ([str(TINY), "--set", "voi.selection=all"], "voi.selection: expected one of"),
        ([str(TINY), "--set", "voi.decision_floor_mps2=0"], "voi.decision_floor_mps2: expected a positive number"),
        ([str(TINY), "--route-files", str(tmp_path / "nope.rou.xml")], "nope.rou.xml: route file not found"),
    ]


def test_bad_input_gives_one_line_and_exit_2(tmp_path, capsys):
    for args, message in errors_cases(tmp_path):
        code, out, err = run_cli(["run", *args, "--quiet", "--no-record", "--out", str(tmp_path / "o")], capsys)
        assert code == 2, (args, err)
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("isac-cosim: error: "), err
        assert message in lines[0], (message, lines[0])
        assert "Traceback" not in err


def test_bad_input_in_a_real_process_has_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "isac_cosim.cli", "run", str(tmp_path / "x.sumocfg")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "Traceback" not in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "isac_cosim.cli", "run"], capture_output=True, text=True)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


@pytest.mark.parametrize("command", [[], ["run"], ["evaluate"], ["replay"], ["log", "info"], ["log", "recover"],
                                     ["log", "foxglove"], ["radio", "probe"], ["config"]])
def test_every_help_works(command, capsys):
    with pytest.raises(SystemExit) as done:
        main([*command, "--help"])
    assert done.value.code == 0
    assert "usage: isac-cosim" in capsys.readouterr().out


def test_bad_decimation_is_a_config_error(tmp_path, capsys):
    code, _, err = run_cli(["run", str(TINY), "--record-decimation", "0", "--quiet", "--out", str(tmp_path / "o")],
                           capsys)
    assert code == 2 and "--set recording.radio_decimation: expected a positive integer, got 0" in err


def test_an_error_during_a_run_aborts_the_log_and_marks_the_metrics(tmp_path):
    """An exception inside the loop: the log stays a readable ``.part`` (aborted, not finalised as if complete),
    metrics.json says what happened, and the error reaches the caller."""
    from isac_cosim import runner
    from isac_cosim.config import load_config
    from isac_cosim.recording import RunLog

    class Boom:
        def __init__(self) -> None:
            self.slots = 0

        def on_long_slot(self, record) -> None:
            self.slots += 1
            if self.slots == 25:
                raise RuntimeError("boom at slot 25")

        def on_short_slot(self, record) -> None:
            pass

    cfg = load_config(None, ["recording.flush_every_s=0.5"])
    run = runner.prepare(TINY, cfg, None, "nearest", 5.0)
    with pytest.raises(RuntimeError, match="boom at slot 25"):
        runner.execute(run, tmp_path / "r", record=True, observers=[Boom()])
    assert not (tmp_path / "r" / "run.mcap").exists() and (tmp_path / "r" / "run.mcap.part").exists()
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert metrics["error"] == "RuntimeError: boom at slot 25" and metrics["interrupted"] is True
    log = RunLog(tmp_path / "r" / "run.mcap.part")
    assert not log.complete and log.channels["/safety/metrics"].message_count >= 10
