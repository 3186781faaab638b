"""The demand statistics of ``traffic/demand.py`` against SUMO itself: expected departures = vehicles SUMO loads."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
import sumolib

from isac_cosim.config import Config
from isac_cosim.traffic.demand import expected_count, expected_departures
from isac_cosim.traffic.roles import make_role_marker
from isac_cosim.traffic.scenario import load_scenario
from isac_cosim.traffic.xmlio import iter_top_level
from scenario_paths import TINY

pytestmark = pytest.mark.sumo

FLOWS = """<routes>
    <vType id="car" vClass="passenger"/>
    <vType id="tram" vClass="tram"/>
    <vTypeDistribution id="mix"><vType id="a" probability="3"/><vType id="b" vClass="bus" probability="1"/>
    </vTypeDistribution>
    <route id="r" edges="{edge}"/>
    <flow id="closed" type="car" begin="0" end="20" period="5" route="r"/>
    <flow id="period" type="car" begin="1" end="31" period="4" route="r"/>
    <vehicle id="v0" type="car" depart="0:00:02" route="r"/>
    <flow id="hourly" type="mix" begin="3" end="47.5" vehsPerHour="400" route="r"/>
    <flow id="spread" type="tram" begin="5" end="45" number="8" route="r"/>
    <flow id="capped" type="car" begin="6" period="2.5" number="5" route="r"/>
    <trip id="late" type="car" depart="50" from="{edge}" to="{edge}"/>
</routes>"""


def planned_departures_s(tmp_path, routes) -> list[float]:
    """When SUMO planned each vehicle to depart (actual depart − insertion delay, from its tripinfo output)."""
    tripinfo = tmp_path / "tripinfo.xml"
    subprocess.run([sumolib.checkBinary("sumo"), "-c", str(TINY), "--route-files", str(routes), "--step-length",
                    "0.5", "--end", "400", "--no-step-log", "true", "--tripinfo-output", str(tripinfo),
                    "--tripinfo-output.write-unfinished", "true"], check=True, capture_output=True)
    return [float(t.attrib["depart"]) - float(t.attrib["departDelay"])
            for t in iter_top_level(tripinfo, "tripinfo output") if t.tag == "tripinfo"]


def test_expected_departures_equal_the_departures_sumo_plans(tmp_path):
    edge = next(e.getID() for e in sumolib.net.readNet(str(TINY.parent / "tiny.net.xml")).getEdges())
    routes = tmp_path / "flows.rou.xml"
    routes.write_text(FLOWS.format(edge=edge))
    sc = load_scenario(TINY, [routes])
    planned = np.array(planned_departures_s(tmp_path, routes))
    assert len(planned) == 32, "a flow's end is exclusive: 'closed' departs 4 times"
    marker, _ = make_role_marker(Config().traffic, 0, sc.vtype_params())
    tram = next(e for e in sc.demand.entries if e.entry_id == "spread")
    for until_s in (0.0, 1.0, 9.0, 9.5, 20.0, 23.5, 40.0, 47.5, 60.0, 1e6):
        expected = sum(expected_count(e, until_s) for e in sc.demand.entries)
        assert expected == np.count_nonzero(planned <= until_s + 1e-9), until_s
        counts = expected_departures(sc.demand, marker, until_s)
        assert counts.cav + counts.hdv + counts.other == pytest.approx(expected)
        assert counts.other == expected_count(tram, until_s), "trams are other traffic"
