"""Place the RSUs of a scenario (MODEL 2: element-0 position p_r, mast height, horizontal ULA axis e_r).

Three sources, chosen by ``traffic.rsu_mode``:

* ``yaml``: ``traffic.rsus`` in the configuration (position, axis, height);
* ``poi``: POIs of type ``rsu`` in the additional files. Optional ``<param>`` keys ``isac.axis_deg`` (axis,
  counter-clockwise from +x) and ``isac.height_m``; without an axis the array is aligned with the nearest edge;
* ``busiest``: along the busiest multi-lane edges of the demand, every ``rsu_spacing_m`` metres, alternating
  between the two kerbs, ``rsu_setback_m`` beyond the outermost lane, axis along the road. Edge volumes are the
  expected road-vehicle passages of the demand (``traffic/demand.py``: route and additional files; trips, flows
  and persons' rides without a route on the shortest path). When the demand names no edges (trips between
  junctions or TAZs, taxis dispatched at run time), the network itself ranks the edges: road lanes × length, so
  the RSUs line the longest multi-lane roads (and the run says so). This is what a user with a plain SUMO scenario
  gets.

``auto`` takes POIs if there are any, else ``traffic.rsus`` if given, else ``busiest``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np

from isac_cosim.config import TrafficConfig
from isac_cosim.errors import ScenarioError
from isac_cosim.traffic import demand as demand_stats
from isac_cosim.traffic.roles import DEFAULT_VCLASS
from isac_cosim.traffic.scenario import Scenario
from isac_cosim.traffic.xmlio import iter_top_level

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
    """The RSU sites listed in ``traffic.rsus`` (``rsu_0``, ``rsu_1``, …; positions and heights [m], array axis
    from ``axis_deg``), source ``yaml``."""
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
    """The RSU sites of the scenario's additional files: every top-level ``<poi type="rsu">``, in file order."""
    sites: list[RsuSite] = []
    for path in scenario.additional_files:
        for poi in iter_top_level(path, "additional file"):
            if poi.tag != "poi" or poi.attrib.get("type") != "rsu":
                continue
            sites.append(_poi_site(scenario, traffic, path, poi, len(sites)))
    return sites


def _poi_site(scenario: Scenario, traffic: TrafficConfig, path, poi: ET.Element, index: int) -> RsuSite:
    pid = poi.attrib.get("id", f"rsu_{index}")
    params = {p.attrib.get("key", ""): p.attrib.get("value", "") for p in poi.findall("param")}
    try:
        if "x" in poi.attrib and "y" in poi.attrib:
            x, y = float(poi.attrib["x"]), float(poi.attrib["y"])
        elif "lane" in poi.attrib:
            lane = scenario.net.getLane(poi.attrib["lane"])
            from sumolib import geomhelper

            x, y = geomhelper.positionAtShapeOffset(lane.getShape(), float(poi.attrib.get("pos", "0")))
            x, y = x, y + float(poi.attrib.get("posLat", "0"))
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


DEFAULT_HORIZON_S = 3600.0
"""Horizon of the edge volumes when the .sumocfg sets no <end>."""


def edge_volumes(scenario: Scenario) -> dict[str, float]:
    """Expected road-vehicle passages per edge from the scenario's begin to its end (or one hour)."""
    until_s = scenario.end_s if scenario.end_s is not None else scenario.begin_s + DEFAULT_HORIZON_S
    return demand_stats.edge_volumes(scenario.demand, scenario.net, until_s, scenario.begin_s)


def network_volumes(scenario: Scenario) -> dict[str, float]:
    """A volume proxy from the network alone: lanes open to road vehicles × edge length [lane·m], per edge."""
    out: dict[str, float] = {}
    for edge in scenario.net.getEdges():
        if edge.getFunction() == "internal":
            continue
        lanes = sum(1 for ln in edge.getLanes() if ln.allows(DEFAULT_VCLASS))
        if lanes:
            out[edge.getID()] = lanes * edge.getLength()
    return out


def placement_volumes(scenario: Scenario) -> tuple[dict[str, float], str]:
    """Edge volumes for automatic placement and where they come from: ``demand``, else ``network``."""
    net = scenario.net
    volumes = {e: v for e, v in edge_volumes(scenario).items() if v > 0 and net.hasEdge(e)}
    if volumes:
        return volumes, "demand"
    return network_volumes(scenario), "network"


def along_busiest_edges(scenario: Scenario, traffic: TrafficConfig,
                        volumes: dict[str, float] | None = None) -> list[RsuSite]:
    """RSUs along the busiest edges by ``volumes`` (default: :func:`placement_volumes`)."""
    from sumolib import geomhelper

    net = scenario.net
    if volumes is None:
        volumes, _ = placement_volumes(scenario)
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


NETWORK_RANKING_NOTE = ("ranked by the network (lanes × length): the demand names no edges (trips between "
                        "junctions or TAZs, or vehicles routed at run time)")


def place_rsus(scenario: Scenario, traffic: TrafficConfig) -> tuple[list[RsuSite], str | None]:
    """RSUs for the configured mode. Returns (sites, note about a default applied or None). Raises on zero RSUs."""
    mode = traffic.rsu_mode
    note = None
    sites: list[RsuSite] = []
    if mode in ("auto", "poi"):
        sites = from_pois(scenario, traffic)
        mode = "poi" if sites or mode == "poi" else "auto"
    if mode == "yaml" or (mode == "auto" and traffic.rsus):
        mode, sites = "yaml", from_config(traffic)
    if mode in ("auto", "busiest"):
        volumes, source = placement_volumes(scenario)
        sites = along_busiest_edges(scenario, traffic, volumes)
        ranking = f", {NETWORK_RANKING_NOTE}" if sites and source == "network" else ""
        if mode == "auto":
            note = (f"no POIs of type 'rsu' and no traffic.rsus: placed {len(sites)} RSU(s) along the busiest "
                    f"multi-lane edges every {traffic.rsu_spacing_m:g} m (traffic.rsu_spacing_m){ranking}")
        elif ranking:
            note = f"RSUs along the busiest edges {NETWORK_RANKING_NOTE}"
        mode = "busiest"
    if not sites:
        hints = {"yaml": "add entries to traffic.rsus", "poi": "add <poi type=\"rsu\" x=.. y=../> to an additional "
                 "file", "busiest": "the demand uses no edges of the network and no edge is open to road vehicles; "
                 "add <poi type=\"rsu\" x=.. y=../> to an additional file or set traffic.rsus"}
        raise ScenarioError(f"{scenario.sumocfg}: zero RSUs (traffic.rsu_mode = {mode}): {hints[mode]}")
    return sites, note
