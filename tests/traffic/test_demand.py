"""Demand read wherever SUMO reads it, and its statistics against brute force and closed forms (files only)."""

from __future__ import annotations

import dataclasses
import gzip
import math

import numpy as np
import pytest

from isac_cosim.config import Config
from isac_cosim.errors import ScenarioError
from isac_cosim.traffic.demand import (
    DemandEntry,
    FlowRate,
    edge_volumes,
    expected_count,
    expected_departures,
    other_traffic_notes,
    parse_time_s,
    read_demand,
)
from isac_cosim.traffic.roles import make_role_marker
from isac_cosim.traffic.rsus import network_volumes, place_rsus, placement_volumes
from isac_cosim.traffic.scenario import load_scenario
from scenario_paths import URBAN

NET = URBAN.parent / "urban_4lane.net.xml"


def traffic(**kw):
    return dataclasses.replace(Config().traffic, **kw)


def write(path, text, *, gz=False):
    path.write_bytes(gzip.compress(text.encode()) if gz else text.encode())
    return path


def scenario_with(tmp_path, *, routes=None, additional=None, extra=""):
    body = f'<net-file value="{NET}"/>'
    if routes:
        body += f'<route-files value="{",".join(str(p) for p in routes)}"/>'
    if additional:
        body += f'<additional-files value="{",".join(str(p) for p in additional)}"/>'
    cfg = tmp_path / "s.sumocfg"
    cfg.write_text(f"<configuration><input>{body}</input>{extra}</configuration>")
    return cfg


def test_time_values():
    assert parse_time_s("12.5") == 12.5 and parse_time_s("1:02:03") == 3723.0 and parse_time_s("2:30") == 150.0
    assert parse_time_s("1:00:00:10") == 86410.0
    assert parse_time_s("triggered") is None and parse_time_s("now") is None


def test_demand_from_route_and_additional_files_includes_and_gzip(tmp_path):
    write(tmp_path / "more.xml", '<routes><vehicle id="inc" depart="3" route="main"/></routes>')
    add = write(tmp_path / "d.add.xml.gz", """<additional>
        <vType id="bus" vClass="bus"/>
        <vTypeDistribution id="mix"><vType id="c" probability="3"/><vType id="r" vClass="rail" probability="1"/>
        </vTypeDistribution>
        <route id="main" edges="WJ1 J1ME MEJ2"/>
        <routeDistribution id="rd"><route id="a" edges="WJ1" probability="1"/><route edges="EJ3" probability="3"/>
        </routeDistribution>
        <flow id="f" type="mix" begin="0" end="10" period="2" route="rd"/>
        <include href="more.xml"/>
        <poi id="p" x="0" y="0"/>
    </additional>""", gz=True)
    rou = write(tmp_path / "r.rou.xml", """<routes>
        <vehicle id="v" type="bus" depart="1"><route edges="WJ1 J1J2 J2J3"/></vehicle>
        <trip id="t" depart="2" from="WJ1" to="J3E" via="J1S1"/>
        <person id="p" depart="4"><walk edges="S1J1"/><ride to="J3E" lines="taxi"/></person>
        <personFlow id="pf" begin="0" end="100" perHour="36"><personTrip from="WJ1" to="J1W" modes="taxi"/>
        </personFlow>
        <container id="box" depart="5"><transport from="WJ1" to="J3E" lines="ANY"/></container>
    </routes>""")
    d = read_demand([rou], [add])
    assert [(e.tag, e.entry_id) for e in d.entries] == [
        ("flow", "f"), ("vehicle", "inc"), ("vehicle", "v"), ("trip", "t"), ("person", "p"), ("personFlow", "pf"),
        ("container", "box")]
    assert {p.name for p in d.files} == {"d.add.xml.gz", "more.xml", "r.rou.xml"}
    assert [(vt.type_id, p) for vt, p in d.type_mix("mix")] == [("c", 0.75), ("r", 0.25)]
    assert d.vtype("r").vclass == "rail" and d.vtype("c").vclass == "passenger"
    assert d.vtype("DEFAULT_BIKETYPE").vclass == "bicycle" and d.vtype("DEFAULT_VEHTYPE").vclass == "passenger"
    assert d.routes["rd"] == ((("WJ1",), 0.25), (("EJ3",), 0.75))
    by_id = {e.entry_id: e for e in d.entries}
    assert by_id["t"].legs == (("WJ1", "J1S1", "J3E"),)
    assert by_id["p"].legs == (("S1J1", "J3E"),), "a ride starts where the walk before it ended"
    assert by_id["pf"].legs == (("WJ1", "J1W"),)
    assert d.vehicle_classes() == {"passenger": {"c", "DEFAULT_VEHTYPE"}, "rail": {"r"}, "bus": {"bus"}}


def brute_force_count(begin, end, period, number, until):
    times = []
    k = 0
    while begin + k * period < end - 1e-12 and (number is None or k < number):
        times.append(begin + k * period)
        k += 1
    return sum(t <= until + 1e-12 for t in times)


def test_fixed_spacing_flows_match_brute_force_enumeration():
    rng = np.random.default_rng(3)
    for _ in range(500):
        begin = float(rng.integers(0, 50))
        end = begin + float(rng.integers(1, 200))
        period = float(rng.choice([0.5, 1.0, 2.5, 3.0, 7.0]))
        number = None if rng.random() < 0.5 else int(rng.integers(1, 40))
        until = float(rng.uniform(-10, 300))
        flow = DemandEntry(None, "flow", "f", "t", flow=FlowRate(begin, end, number, period_s=period))
        assert expected_count(flow, until) == brute_force_count(begin, end, period, number, until)


def test_random_flows_and_single_entries():
    poisson = DemandEntry(None, "flow", "f", "t", flow=FlowRate(10.0, 110.0, None, poisson_rate_per_s=0.2))
    assert expected_count(poisson, 60.0) == pytest.approx(0.2 * 50) and expected_count(poisson, 500) == 20.0
    bernoulli = DemandEntry(None, "flow", "f", "t", flow=FlowRate(None, None, 7, probability_per_s=0.3))
    assert expected_count(bernoulli, 10.0, sim_begin_s=5.0) == pytest.approx(1.5)
    assert expected_count(bernoulli, 1e5) == 7.0, "number caps a random flow"
    no_end = DemandEntry(None, "flow", "f", "t", flow=FlowRate(0.0, None, None, period_s=3600.0))
    assert expected_count(no_end, 1e9) == 24.0, "a flow without end runs for SUMO's default 24 h"
    assert expected_count(DemandEntry(None, "vehicle", "v", "t", depart_s=5.0), 4.9) == 0.0
    assert expected_count(DemandEntry(None, "vehicle", "v", "t", depart_s=5.0), 5.0) == 1.0
    assert expected_count(DemandEntry(None, "vehicle", "v", "t", depart_s=None), 0.0) == 1.0, "triggered counts"


def test_flow_attributes_give_their_rates(tmp_path):
    rou = write(tmp_path / "r.rou.xml", """<routes>
        <flow id="vph" begin="0" end="3600" vehsPerHour="720" route="r"/>
        <flow id="num" begin="100" end="200" number="4" route="r"/>
        <flow id="exp" begin="0" end="100" period="exp(0.5)" route="r"/>
        <flow id="hms" begin="0:01:00" end="0:02:00" period="10" route="r"/>
    </routes>""")
    by_id = {e.entry_id: e for e in read_demand([rou]).entries}
    assert by_id["vph"].flow.period_s == 5.0 and expected_count(by_id["vph"], 1e9) == 720
    assert by_id["num"].flow.period_s == 25.0 and expected_count(by_id["num"], 150.0) == 3
    assert by_id["exp"].flow.poisson_rate_per_s == 0.5 and expected_count(by_id["exp"], 1e9) == 50.0
    assert expected_count(by_id["hms"], 1e9) == 6 and expected_count(by_id["hms"], 59.0) == 0


@pytest.mark.parametrize("flow, message", [
    ('<flow id="f" period="x"/>', "flow 'f': period='x' is not a number"),
    ('<flow id="f" period="-1"/>', "flow 'f': period must be positive"),
    ('<flow id="f" begin="soon" period="1"/>', "flow 'f': begin='soon' is not a time"),
    ('<flow id="f" end="9"/>', "flow 'f': needs one of period"),
    ('<vTypeDistribution id="d" vTypes="a b" probabilities="1 x"/>', "vTypeDistribution 'd': probabilities"),
    ('<include href="nowhere.xml"/>', "nowhere.xml: file included by r.rou.xml not found"),
])
def test_bad_demand_is_one_line_naming_the_file(tmp_path, flow, message):
    rou = write(tmp_path / "r.rou.xml", f"<routes>{flow}</routes>")
    with pytest.raises(ScenarioError) as err:
        read_demand([rou])
    assert message in str(err.value) and "\n" not in str(err.value)
    assert "r.rou.xml" in str(err.value)


def test_expected_departures_by_role(tmp_path):
    rou = write(tmp_path / "r.rou.xml", """<routes>
        <vType id="cav" vClass="passenger"><param key="isac.role" value="CAV"/></vType>
        <vType id="hdv" vClass="truck"/>
        <vType id="train" vClass="rail"><param key="isac.role" value="CAV"/></vType>
        <vTypeDistribution id="mix" vTypes="cav hdv train" probabilities="2 1 1"/>
        <flow id="m" type="mix" begin="0" end="100" period="1" route="r"/>
        <vehicle id="c" type="cav" depart="5" route="r"/>
        <vehicle id="late" type="cav" depart="500" route="r"/>
        <person id="p" depart="1"><walk edges="WJ1"/></person>
    </routes>""")
    d = read_demand([rou])
    param, _ = make_role_marker(traffic(), 0, {vt.type_id: dict(vt.params) for vt in d.vtypes.values()})
    counts = expected_departures(d, param, until_s=100.0)
    assert (counts.cav, counts.hdv, counts.other, counts.persons) == pytest.approx((51.0, 25.0, 25.0, 1.0))
    random, _ = make_role_marker(traffic(cav_share=0.4), 0, {})
    counts = expected_departures(d, random, until_s=1000.0)
    assert counts.cav == pytest.approx(0.4 * 77) and counts.hdv == pytest.approx(0.6 * 77)
    assert counts.other == pytest.approx(25.0), "a share of road vehicles only: trains never"


def test_edge_volumes_from_routes_distributions_trips_and_rides(tmp_path):
    import sumolib

    net = sumolib.net.readNet(str(NET))
    rou = write(tmp_path / "r.rou.xml", """<routes>
        <vType id="bike" vClass="bicycle"/>
        <route id="main" edges="WJ1 J1ME MEJ2"/>
        <routeDistribution id="rd"><route edges="WJ1" probability="1"/><route edges="EJ3" probability="3"/>
        </routeDistribution>
        <flow id="f" begin="0" end="40" period="1" route="rd"/>
        <vehicle id="v" depart="0" route="main"/>
        <vehicle id="b" type="bike" depart="0" route="main"/>
        <trip id="t" depart="0" from="WJ1" to="J3E"/>
        <person id="p" depart="0"><ride from="N1J1" to="J1S1" lines="taxi"/><walk edges="J1S1"/></person>
        <person id="walker" depart="0"><walk from="WJ1" to="J1ME"/></person>
        <trip id="jt" depart="0" fromJunction="W" toJunction="E"/>
    </routes>""")
    vol = edge_volumes(read_demand([rou]), net, until_s=3600.0)
    expected = {"WJ1": 10 + 1 + 1, "EJ3": 30, "J1ME": 1 + 1, "MEJ2": 1 + 1, "J2J3": 1, "J3E": 1, "N1J1": 1,
                "J1S1": 1}
    assert vol == pytest.approx(expected), "bicycles, walks and junction trips add nothing"


def test_rsus_fall_back_to_the_network_when_the_demand_names_no_edges(tmp_path):
    rou = write(tmp_path / "j.rou.xml", '<routes><trip id="a" depart="0" fromJunction="W" toJunction="E"/>'
                '<person id="p" depart="0"><personTrip fromJunction="N1" toJunction="S3" modes="taxi"/></person>'
                "</routes>")
    sc = load_scenario(scenario_with(tmp_path, routes=[rou]))
    volumes, source = placement_volumes(sc)
    assert source == "network" and volumes == network_volumes(sc)
    net = sc.net
    for eid, v in volumes.items():
        edge = net.getEdge(eid)
        assert v == pytest.approx(edge.getLaneNumber() * edge.getLength())
    sites, note = place_rsus(sc, traffic())
    assert sites and "ranked by the network" in note
    assert all(abs(s.pos_m[1]) > 16.0 for s in sites), "along the four-lane main road, outside it"
    sites_busiest, note = place_rsus(sc, traffic(rsu_mode="busiest"))
    assert len(sites_busiest) == len(sites) and "ranked by the network" in note


def test_scenario_finds_demand_in_additional_files_and_says_what_it_dropped(tmp_path):
    add = write(tmp_path / "demand.add.xml", '<additional><vType id="t" vClass="tram"/>'
                '<vehicle id="a" depart="0"><route edges="WJ1"/></vehicle>'
                '<vehicle id="tr" type="t" depart="0"><route edges="WJ1"/></vehicle></additional>')
    gui = '<gui_only><osg-view value="true"/><gui-settings-file value="view.xml"/></gui_only>'
    sc = load_scenario(scenario_with(tmp_path, additional=[add], extra=gui))
    assert sc.route_files == () and len(sc.demand.entries) == 2
    assert sc.gui_options == ("osg-view", "gui-settings-file")
    assert len(sc.notes) == 2 and all("gui_only" in n for n in sc.notes)
    notes = other_traffic_notes(sc.demand)
    assert len(notes) == 1 and "'tram'" in notes[0] and "vType t" in notes[0]


def test_no_demand_anywhere(tmp_path):
    add = write(tmp_path / "types.add.xml", '<additional><vType id="a"/></additional>')
    with pytest.raises(ScenarioError, match="no demand: the configuration has no <route-files>"):
        load_scenario(scenario_with(tmp_path, additional=[add]))
    empty = write(tmp_path / "empty.rou.xml", "<routes/>")
    with pytest.raises(ScenarioError, match="empty.rou.xml: empty demand"):
        load_scenario(scenario_with(tmp_path, routes=[empty], additional=[add]))


def test_file_lists_split_on_commas_only(tmp_path):
    spaced = write(tmp_path / "my demand.rou.xml", '<routes><vehicle id="a" depart="0" route="r"/></routes>')
    sc = load_scenario(scenario_with(tmp_path, routes=[spaced]))
    assert sc.route_files == (spaced.resolve(),)
    assert math.isfinite(expected_count(sc.demand.entries[0], 0.0))


def test_configuration_times_may_be_clock_values(tmp_path):
    rou = write(tmp_path / "r.rou.xml", '<routes><vehicle id="a" depart="0" route="r"/></routes>')
    sc = load_scenario(scenario_with(tmp_path, routes=[rou],
                                     extra='<time><begin value="0:10:00"/><end value="1:00:00"/></time>'))
    assert (sc.begin_s, sc.end_s) == (600.0, 3600.0)
    bad = scenario_with(tmp_path, routes=[rou], extra='<time><end value="later"/></time>')
    with pytest.raises(ScenarioError, match="<end value='later'> is not a number"):
        load_scenario(bad)
