"""Scenario parsing, demand swap, RSU placement modes and CAV/HDV marking (SUMO-free: files only)."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from isac_cosim.config import Config, RsuConfig
from isac_cosim.errors import ConfigError, ScenarioError
from isac_cosim.traffic.roles import make_role_marker, uniform_from_id
from isac_cosim.traffic.rsus import edge_volumes, place_rsus
from isac_cosim.traffic.scenario import load_scenario, long_slot_s
from scenario_paths import TINY, URBAN


def traffic(**kw):
    return dataclasses.replace(Config().traffic, **kw)


def test_parses_sumocfg_files_and_times():
    sc = load_scenario(URBAN)
    assert sc.net_file.name == "urban_4lane.net.xml"
    assert [p.name for p in sc.route_files] == ["demand_high.rou.xml"]
    assert [p.name for p in sc.additional_files] == ["rsus.add.xml", "stops.add.xml"]
    assert (sc.step_length_s, sc.begin_s, sc.end_s) == (0.1, 0.0, 900.0)
    assert long_slot_s(sc, None) == 0.1 and long_slot_s(sc, 0.2) == 0.2


def test_demand_swap_replaces_route_files():
    low = URBAN.parent / "demand_low.rou.xml"
    sc = load_scenario(URBAN, [str(low)])
    assert sc.route_files == (low.resolve(),)
    full = len(load_scenario(URBAN).demand.entries)
    assert len(sc.demand.entries) == full
    def departures_from_wj1(path):  # flows over [0, 900 s): h veh/h inserts ceil(900 h / 3600), a period T 900 / T
        text = path.read_text()
        hourly = re.findall(r'from="WJ1"[^>]*vehsPerHour="([0-9.]+)"', text)
        periods = re.findall(r'from="WJ1"[^>]*period="([0-9.]+)"', text)
        assert hourly
        return (sum(math.ceil(900 * float(h) / 3600 - 1e-9) for h in hourly)
                + sum(math.ceil(900 / float(t) - 1e-9) for t in periods))

    assert edge_volumes(sc)["WJ1"] == departures_from_wj1(low)
    assert edge_volumes(load_scenario(URBAN))["WJ1"] == departures_from_wj1(URBAN.parent / "demand_high.rou.xml")


def test_rsus_from_pois():
    sites, note = place_rsus(load_scenario(URBAN), traffic())
    assert note is None
    assert [s.source for s in sites] == ["poi"] * 4
    np.testing.assert_allclose([s.pos_m for s in sites], [[125, 20, 15], [375, -20, 15], [625, 20, 15], [875, -20, 15]])
    np.testing.assert_allclose(sites[0].axis, [1, 0, 0])


def test_rsus_from_yaml():
    t = traffic(rsu_mode="yaml", rsus=(RsuConfig(10, 5, 90, 12), RsuConfig(50, -5, 0, 20)))
    sites, _ = place_rsus(load_scenario(TINY), t)
    np.testing.assert_allclose(sites[0].pos_m, [10, 5, 12])
    np.testing.assert_allclose(sites[0].axis, [0, 1, 0], atol=1e-12)
    assert [s.source for s in sites] == ["yaml", "yaml"]


def test_rsus_along_busiest_edges_alternate_sides_outside_the_road():
    sc = load_scenario(URBAN)
    sites, _ = place_rsus(sc, traffic(rsu_mode="busiest", rsu_spacing_m=250.0, rsu_setback_m=2.0))
    assert len(sites) == 4
    xy = np.array([s.pos_m[:2] for s in sites])
    order = np.argsort(xy[:, 0])
    ys = xy[order, 1]
    # outside the road by the setback: 4 lanes × 4 m on each side, 5 where an acceleration lane joins (MODEL 13)
    assert set(np.round(np.abs(ys), 6)) <= {16.0 + 2.0, 20.0 + 2.0}
    assert np.all(ys[:-1] * ys[1:] < 0), "sides alternate along the road"
    assert np.all(np.abs(np.diff(np.sort(xy[:, 0]))) > 125.0)
    assert all(abs(s.axis[1]) < 1e-9 for s in sites), "axis along the road"
    assert all(s.pos_m[2] == 15.0 for s in sites)


def test_auto_mode_falls_back_to_busiest_and_says_so(tmp_path):
    cfg = tmp_path / "plain.sumocfg"
    cfg.write_text(f"""<configuration><input><net-file value="{URBAN.parent / 'urban_4lane.net.xml'}"/>
      <route-files value="{URBAN.parent / 'demand_low.rou.xml'}"/></input></configuration>""")
    sites, note = place_rsus(load_scenario(cfg), traffic())
    assert sites and all(s.source == "busiest" for s in sites)
    assert "busiest" in note


def test_zero_rsus_is_an_error():
    with pytest.raises(ScenarioError, match="zero RSUs"):
        place_rsus(load_scenario(TINY), traffic(rsu_mode="yaml"))


def test_role_from_vtype_param():
    sc = load_scenario(TINY)
    marker, note = make_role_marker(traffic(), 0, sc.vtype_params())
    assert marker.mode == "param" and note is None
    assert marker.is_cav("v01", "cav") and not marker.is_cav("v02", "hdv") and not marker.is_cav("v00", "hdv_slow")


def test_role_from_pattern_and_bad_pattern():
    marker, _ = make_role_marker(traffic(role_mode="pattern", cav_vtype_pattern="^cav|auto"), 0, {})
    assert marker.is_cav("x", "cav") and marker.is_cav("y", "my_auto") and not marker.is_cav("z", "hdv")
    with pytest.raises(ConfigError, match="cav_vtype_pattern"):
        make_role_marker(traffic(role_mode="pattern", cav_vtype_pattern="(unclosed"), 0, {})


def test_random_roles_are_seeded_by_id_and_match_the_share():
    marker, note = make_role_marker(traffic(cav_share=0.3), seed=5, vtype_params={})
    assert marker.mode == "random" and "0.3" in note
    ids = [f"flow.{i}" for i in range(4000)]
    draws = np.array([marker.is_cav(v, "DEFAULT_VEHTYPE") for v in ids])
    assert abs(draws.mean() - 0.3) < 4 * np.sqrt(0.3 * 0.7 / len(ids))
    assert [marker.is_cav(v, "x") for v in reversed(ids)] == list(draws[::-1]), "order-independent"
    other, _ = make_role_marker(traffic(cav_share=0.3), seed=6, vtype_params={})
    assert [other.is_cav(v, "x") for v in ids] != list(draws)
    assert 0.0 <= uniform_from_id(0, "a") < 1.0


@pytest.mark.parametrize("body, message", [
    (None, "SUMO configuration not found"),
    ("<configuration><input>", "malformed XML"),
    ("<configuration><input><route-files value='x.rou.xml'/></input></configuration>", "no <net-file>"),
    ("<configuration><input><net-file value='missing.net.xml'/></input></configuration>", "network file not found"),
])
def test_bad_scenarios(tmp_path, body, message):
    cfg = tmp_path / "bad.sumocfg"
    if body is not None:
        cfg.write_text(body)
    with pytest.raises(ScenarioError, match=message) as err:
        load_scenario(cfg)
    assert "\n" not in str(err.value)


def test_empty_demand(tmp_path):
    empty = tmp_path / "empty.rou.xml"
    empty.write_text("<routes><vType id='a'/></routes>")
    with pytest.raises(ScenarioError, match="empty demand"):
        load_scenario(TINY, [str(empty)])
    bad = tmp_path / "bad.rou.xml"
    bad.write_text("<routes><vehicle")
    with pytest.raises(ScenarioError, match="bad.rou.xml: malformed XML"):
        load_scenario(TINY, [str(bad)])
