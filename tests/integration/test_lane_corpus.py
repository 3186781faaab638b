"""CAVs that follow their route on networks written by nobody here (issue 21, MODEL 7.4a): a netgenerate spider with
randomTrips demand, and an on-ramp whose acceleration lane drops (netconvert from plain XML). SUMO makes no lane
change for a CAV; the CAVs must change lanes themselves, and none may end in an emergency stop at a lane end."""

from __future__ import annotations

import importlib.util
import re
import subprocess
from pathlib import Path

import pytest
import sumolib
from test_scenario_corpus import isac_run, random_trips, read_json, sumocfg

from isac_cosim.config import CAV_NAVIGATION

pytestmark = [pytest.mark.sumo, pytest.mark.slow]

LANE_END_STOP = re.compile(r"emergency stop at the end of lane")
CLASSIFY = Path(__file__).resolve().parents[2] / "scripts" / "classify_collisions.py"


def classify_run(run: Path) -> dict:
    """``scripts/classify_collisions.py`` on a run directory."""
    spec = importlib.util.spec_from_file_location("classify_collisions", CLASSIFY)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.classify_run(run)

RAMP_NODES = """<nodes><node id="a" x="0" y="0"/><node id="b" x="600" y="0"/><node id="c" x="800" y="0"/>
<node id="d" x="1400" y="0"/><node id="r" x="300" y="-60"/></nodes>"""
RAMP_EDGES = """<edges><edge id="main" from="a" to="b" numLanes="2" speed="25"/>
<edge id="ramp" from="r" to="b" numLanes="1" speed="20"/><edge id="acc" from="b" to="c" numLanes="3" speed="25"/>
<edge id="out" from="c" to="d" numLanes="2" speed="25"/></edges>"""
RAMP_CONNECTIONS = """<connections>
<connection from="main" to="acc" fromLane="0" toLane="1"/><connection from="main" to="acc" fromLane="1" toLane="2"/>
<connection from="ramp" to="acc" fromLane="0" toLane="0"/>
<connection from="acc" to="out" fromLane="1" toLane="0"/><connection from="acc" to="out" fromLane="2" toLane="1"/>
</connections>"""
RAMP_DEMAND = """<routes><vType id="car" vClass="passenger" length="4.5" maxSpeed="25"/>
<route id="rm" edges="main acc out"/><route id="rr" edges="ramp acc out"/>
<flow id="m" type="car" begin="0" end="300" vehsPerHour="1800" route="rm" departLane="random" departSpeed="max"/>
<flow id="r" type="car" begin="0" end="300" vehsPerHour="500" route="rr" departLane="0" departSpeed="max"/>
</routes>"""


def ramp_scenario(tmp: Path) -> Path:
    """Two main lanes and a one-lane on-ramp into a 200 m edge of three lanes whose rightmost (the acceleration lane)
    does not continue: every ramp vehicle must change left."""
    for name, text in (("r.nod.xml", RAMP_NODES), ("r.edg.xml", RAMP_EDGES), ("r.con.xml", RAMP_CONNECTIONS),
                       ("ramp.rou.xml", RAMP_DEMAND)):
        (tmp / name).write_text(text)
    subprocess.run([sumolib.checkBinary("netconvert"), "-n", "r.nod.xml", "-e", "r.edg.xml", "-x", "r.con.xml",
                    "-o", "ramp.net.xml"], check=True, capture_output=True, cwd=tmp)
    return sumocfg(tmp / "ramp.sumocfg", '<net-file value="ramp.net.xml"/><route-files value="ramp.rou.xml"/>',
                   end_s=300.0)


def spider_scenario(tmp: Path) -> Path:
    """netgenerate --spider (5 arms, 3 rings, 3 lanes, priority junctions) with randomTrips demand."""
    subprocess.run([sumolib.checkBinary("netgenerate"), "--spider", "--spider.arm-number", "5",
                    "--spider.circle-number", "3", "--default.lanenumber", "3", "--no-turnarounds", "true",
                    "--output-file", str(tmp / "spider.net.xml")], check=True, capture_output=True)
    random_trips(tmp / "spider.net.xml", tmp / "spider.trips.xml", "-r", str(tmp / "spider.rou.xml"), "-e", "300",
                 "-p", "0.25")
    return sumocfg(tmp / "spider.sumocfg", '<net-file value="spider.net.xml"/><route-files value="spider.rou.xml"/>',
                   end_s=300.0)


@pytest.mark.parametrize("build", [ramp_scenario, spider_scenario], ids=["ramp", "spider"])
def test_cavs_change_lanes_along_their_route(capsys, tmp_path, build):
    cfg = build(tmp_path)
    out = tmp_path / "run"
    nav = [arg for item in CAV_NAVIGATION for arg in ("--set", item)]
    code, err = isac_run(capsys, cfg, out, "--policy", "none", "--seed", "1", *nav, duration=25.0)
    assert code == 0, err
    metrics = read_json(out / "metrics.json")
    log = (out / "sumo.log").read_text() if (out / "sumo.log").exists() else ""
    assert not LANE_END_STOP.search(log), [line for line in log.splitlines() if LANE_END_STOP.search(line)][:3]
    assert metrics["sumo_override_ratio"] < 0.01
    assert metrics["override_lane_end"] == 0.0
    for key in ("override_junction", "override_other", "cav_arrival_ratio", "hdv_arrival_ratio"):
        assert key in metrics
    assert metrics["collisions_lateral"] == 0
    faults = classify_run(out)
    assert len(faults["collisions"]) == metrics["collisions"]
    assert faults["cav_at_fault"] == 0, faults["collisions"]


def test_collision_lines_of_sumo_log_are_read_once_per_collision():
    spec = importlib.util.spec_from_file_location("classify_collisions", CLASSIFY)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    log = """Warning: Vehicle '40'; junction collision with vehicle '5', lane=':B1_14_0', gap=-1.00, latGap=0.00, time=15.90, stage=move.
Warning: Vehicle '40'; junction collision with vehicle '5', lane=':B1_14_0', gap=-1.00, latGap=0.00, time=16.00, stage=move.
Warning: Vehicle '146'; collision with vehicle '153', lane='A1B1_0', gap=-4.71, latGap=-1.80, time=52.00, stage=move.
Warning: Vehicle '36'; side collision with vehicle '174', lane='A1B5_0', gap=-1.00, latGap=-0.10, time=46.60, stage=move.
"""  # noqa: E501
    events = module.read_collisions(log)
    assert [(e["collider"], e["victim"], e["kind"]) for e in events] == [
        ("40", "5", "junction"), ("146", "153", "collision"), ("36", "174", "side")]
