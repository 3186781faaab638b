"""Place the RSUs of a scenario (MODEL 2: element-0 position p_r, mast height, horizontal ULA axis e_r).

Three sources, chosen by ``traffic.rsu_mode``:

* ``yaml``: ``traffic.rsus`` in the configuration (position, axis, height);
* ``poi``: POIs of type ``rsu`` in the additional files. Optional ``<param>`` keys ``isac.axis_deg`` (axis,
  counter-clockwise from +x) and ``isac.height_m``; without an axis the array is aligned with the nearest edge;
* ``busiest``: along the busiest multi-lane edges of the demand, every ``rsu_spacing_m`` metres, alternating
  between the two kerbs, ``rsu_setback_m`` beyond the outermost lane, axis along the road. Edge volumes come from
  the route files (vehicles, trips and flows; trips and flows without a route are routed on the shortest path).
  This is what a user with a plain SUMO scenario gets.

``auto`` takes POIs if there are any, else ``traffic.rsus`` if given, else ``busiest``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from isac_cosim.config import TrafficConfig
from isac_cosim.errors import ScenarioError
from isac_cosim.traffic.scenario import Scenario, parse_xml

BUSY_SHARE = 0.5
"""Edges carrying at least this share of the busiest edge's volume are candidates for automatic RSUs."""


@dataclass(frozen=True)
class RsuSite:
    """One RSU: ``pos_m`` (3,) element-0 position with z = mast height, ``axis`` (3,) unit horizontal."""

    rsu_id: str
    pos_m: np.ndarray
    axis: np.ndarray
    source: str


def _axis(deg: float) -> np.ndarray:
    return np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg)), 0.0])


def _site(rsu_id: str, x: float, y: float, height: float, axis_deg: float, source: str) -> RsuSite:
    return RsuSite(rsu_id, np.array([x, y, height], float), _axis(axis_deg), source)


def from_config(traffic: TrafficConfig) -> list[RsuSite]:
    return [_site(f"rsu_{i}", r.x_m, r.y_m, r.height_m, r.axis_deg, "yaml") for i, r in enumerate(traffic.rsus)]


def _edge_angle_deg(shape: list[tuple[float, float]], offset_m: float) -> float:
    from sumolib import geomhelper

    pos = 0.0
    for (x0, y0), (x1, y1) in zip(shape[:-1], shape[1:]):
        seg = math.hypot(x1 - x0, y1 - y0)
        if pos + seg >= offset_m or (x1, y1) == shape[-1]:
            return math.degrees(math.atan2(y1 - y0, x1 - x0))
        pos += seg
    return math.degrees(geomhelper.angleTo2D(shape[0], shape[-1]))


def from_pois(scenario: Scenario, traffic: TrafficConfig) -> list[RsuSite]:
    sites: list[RsuSite] = []
    for path in scenario.additional_files:
        root = parse_xml(path, "additional file")
        for poi in root.iter("poi"):
            if poi.attrib.get("type") != "rsu":
                continue
            sites.append(_poi_site(scenario, traffic, path, poi, len(sites)))
    return sites


def _poi_site(scenario: Scenario, traffic: TrafficConfig, path, poi: ET.Element, index: int) -> RsuSite:
    pid = poi.attrib.get("id", f"rsu_{index}")
    params = {p.attrib.get("key"): p.attrib.get("value") for p in poi.findall("param")}
    try:
        if "x" in poi.attrib and "y" in poi.attrib:
            x, y = float(poi.attrib["x"]), float(poi.attrib["y"])
        elif "lane" in poi.attrib:
            lane = scenario.net.getLane(poi.attrib["lane"])
            from sumolib import geomhelper

            x, y = geomhelper.positionAtShapeOffset(lane.getShape(), float(poi.attrib.get("pos", 0.0)))
            x, y = x, y + float(poi.attrib.get("posLat", 0.0))
        else:
            raise ScenarioError(f"{path}: POI {pid!r} of type 'rsu' needs x and y (or lane and pos)")
        height = float(params.get("isac.height_m", traffic.rsu_height_m))
        if "isac.axis_deg" in params:
            axis_deg = float(params["isac.axis_deg"])
        else:
            edges = scenario.net.getNeighboringEdges(x, y, r=200.0)
            if not edges:
                raise ScenarioError(f"{path}: POI {pid!r}: no edge within 200 m to align the array with; "
                                    "add <param key=\"isac.axis_deg\" value=\"...\"/>")
            edge, _ = min(edges, key=lambda ed: ed[1])
            from sumolib import geomhelper

            off = geomhelper.polygonOffsetWithMinimumDistanceToPoint((x, y), edge.getShape())
            axis_deg = _edge_angle_deg(edge.getShape(), off)
    except (KeyError, ValueError) as exc:
        raise ScenarioError(f"{path}: POI {pid!r}: bad value ({exc})") from None
    if height <= 0:
        raise ScenarioError(f"{path}: POI {pid!r}: isac.height_m must be positive, got {height}")
    return _site(pid, x, y, height, axis_deg, "poi")


def _flow_count(el: ET.Element, default_end_s: float) -> float:
    a = el.attrib
    if el.tag != "flow":
        return 1.0
    begin = float(a.get("begin", 0.0))
    end = float(a.get("end", default_end_s))
    span = max(end - begin, 0.0)
    if "number" in a:
        return float(a["number"])
    for key in ("vehsPerHour", "perHour"):
        if key in a:
            return float(a[key]) * span / 3600.0
    if "period" in a:
        period = a["period"].removeprefix("exp(").removesuffix(")")
        value = float(period)
        return span / value if not a["period"].startswith("exp(") else span * value
    if "probability" in a:
        return float(a["probability"]) * span
    return 1.0


def edge_volumes(scenario: Scenario) -> dict[str, float]:
    """Expected vehicles per edge over the demand (MODEL-free traffic statistic used for auto placement)."""
    net = scenario.net
    volumes: dict[str, float] = defaultdict(float)
    named_routes: dict[str, list[str]] = {}
    for path in scenario.route_files:
        for r in parse_xml(path, "route file").iter("route"):
            if "id" in r.attrib:
                named_routes[r.attrib["id"]] = r.attrib.get("edges", "").split()
    paths: dict[tuple[str, str], list[str]] = {}
    end_s = scenario.end_s or 3600.0
    for path, _, el in scenario.demand_elements():
        try:
            weight = _flow_count(el, end_s)
        except ValueError:
            raise ScenarioError(f"{path}: {el.tag} {el.attrib.get('id', '')!r}: unreadable count/rate") from None
        child = el.find("route")
        if child is not None:
            edges = child.attrib.get("edges", "").split()
        elif "route" in el.attrib:
            edges = named_routes.get(el.attrib["route"], [])
        elif "from" in el.attrib and "to" in el.attrib:
            key = (el.attrib["from"], el.attrib["to"])
            if key not in paths:
                try:
                    found, _ = net.getShortestPath(net.getEdge(key[0]), net.getEdge(key[1]))
                except KeyError:
                    raise ScenarioError(f"{path}: {el.tag} {el.attrib.get('id', '')!r}: edge {key} not in the "
                                        "network") from None
                paths[key] = [e.getID() for e in found] if found else [key[0], key[1]]
            edges = paths[key]
        else:
            edges = []
        for e in edges:
            volumes[e] += weight
    return dict(volumes)


def along_busiest_edges(scenario: Scenario, traffic: TrafficConfig) -> list[RsuSite]:
    from sumolib import geomhelper

    net = scenario.net
    volumes = edge_volumes(scenario)
    multi = {e: v for e, v in volumes.items() if net.hasEdge(e) and net.getEdge(e).getLaneNumber() >= 2 and v > 0}
    if not multi:
        multi = {e: v for e, v in volumes.items() if net.hasEdge(e) and v > 0}
    if not multi:
        return []
    top = max(multi.values())
    candidates = sorted((e for e, v in multi.items() if v >= BUSY_SHARE * top), key=lambda e: (-multi[e], e))
    spacing = traffic.rsu_spacing_m
    spots: list[tuple[np.ndarray, np.ndarray, float, float, float]] = []
    for eid in candidates:
        edge = net.getEdge(eid)
        shape = edge.getShape()
        length = geomhelper.polyLength(shape)
        opposite = [o for o in edge.getToNode().getOutgoing() if o.getToNode() == edge.getFromNode()]
        lanes = list(edge.getLanes()) + [ln for o in opposite for ln in o.getLanes()]
        n_here = max(1, int(length // spacing))
        for k in range(n_here):
            s = (k + 0.5) * length / n_here
            p = np.array(geomhelper.positionAtShapeOffset(shape, s))
            if any(np.linalg.norm(p - q[0]) < 0.5 * spacing for q in spots):
                continue
            ang = math.radians(_edge_angle_deg(shape, s))
            if math.cos(ang) < -1e-9 or (abs(math.cos(ang)) <= 1e-9 and math.sin(ang) < 0):
                ang += math.pi
            normal = np.array([-math.sin(ang), math.cos(ang)])
            lateral = []
            for ln in lanes:
                off = geomhelper.polygonOffsetWithMinimumDistanceToPoint(tuple(p), ln.getShape())
                c = float(np.dot(np.array(geomhelper.positionAtShapeOffset(ln.getShape(), off)) - p, normal))
                lateral += [c + ln.getWidth() / 2.0, c - ln.getWidth() / 2.0]
            spots.append((p, normal, max(lateral), min(lateral), ang))
            if len(spots) >= traffic.rsu_max_count:
                break
        if len(spots) >= traffic.rsu_max_count:
            break
    if not spots:
        return []
    points = np.array([sp[0] for sp in spots])
    centred = points - points.mean(axis=0)
    principal = np.linalg.svd(centred, full_matrices=False)[2][0] if len(spots) > 1 else np.array([1.0, 0.0])
    order = np.argsort(centred @ principal, kind="stable")
    sites: list[RsuSite] = []
    for rank, i in enumerate(order.tolist()):
        p, normal, left, right, ang = spots[i]
        d = (left + traffic.rsu_setback_m) if rank % 2 == 0 else (right - traffic.rsu_setback_m)
        x, y = p + d * normal
        sites.append(_site(f"rsu_{rank}", float(x), float(y), traffic.rsu_height_m, math.degrees(ang), "busiest"))
    return sites


def place_rsus(scenario: Scenario, traffic: TrafficConfig) -> tuple[list[RsuSite], str | None]:
    """RSUs for the configured mode. Returns (sites, note about a default applied or None). Raises on zero RSUs."""
    mode = traffic.rsu_mode
    note = None
    if mode == "auto":
        sites = from_pois(scenario, traffic)
        if sites:
            mode = "poi"
        elif traffic.rsus:
            mode, sites = "yaml", from_config(traffic)
        else:
            mode, sites = "busiest", along_busiest_edges(scenario, traffic)
            note = (f"no POIs of type 'rsu' and no traffic.rsus: placed {len(sites)} RSU(s) along the busiest "
                    f"multi-lane edges every {traffic.rsu_spacing_m:g} m (traffic.rsu_spacing_m)")
    elif mode == "yaml":
        sites = from_config(traffic)
    elif mode == "poi":
        sites = from_pois(scenario, traffic)
    else:
        sites = along_busiest_edges(scenario, traffic)
    if not sites:
        hints = {"yaml": "add entries to traffic.rsus", "poi": "add <poi type=\"rsu\" x=.. y=../> to an additional "
                 "file", "busiest": "the demand uses no edges of the network"}
        raise ScenarioError(f"{scenario.sumocfg}: zero RSUs (traffic.rsu_mode = {mode}): {hints[mode]}")
    return sites, note
