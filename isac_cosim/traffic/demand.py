"""The demand of a scenario, read where SUMO reads it, and the statistics drawn from it.

SUMO takes demand from the route files *and* from the additional files (both may hold every demand element), plain
or gzipped, and follows ``<include href="..."/>`` (relative to the including file). :func:`read_demand` does the
same, through ``traffic/xmlio.py``, streaming each file once. It keeps:

* the entries: ``vehicle``, ``trip`` and ``flow`` (vehicles); ``person`` and ``personFlow`` (persons);
  ``container`` and ``containerFlow`` (freight; read, counted as demand, but neither vehicles nor persons);
* what they refer to: ``vType`` (vClass and ``<param>`` s), ``vTypeDistribution`` (members given by ``vTypes`` and
  ``probabilities``, or nested vTypes with ``probability``), ``route`` and ``routeDistribution`` (named, or nested
  in an entry).

Two statistics (expected values from the demand as written, not a simulation):

* :func:`expected_departures`: departures up to a time, by role (CAV, HDV, other traffic) and persons; the RL
  environment sizes its pool of CAV agents with it;
* :func:`edge_volumes`: expected road-vehicle passages per edge; the automatic RSU placement uses it.

Roles follow ``traffic/roles.py``: only road vehicles (:data:`isac_cosim.traffic.roles.ROAD_VEHICLE_CLASSES`) can
be CAVs or HDVs; the rest is other traffic.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from isac_cosim.errors import ScenarioError
from isac_cosim.traffic.roles import DEFAULT_VCLASS, ROLE_PARAM, RoleMarker, is_road_vehicle
from isac_cosim.traffic.xmlio import iter_top_level

VEHICLE_TAGS = ("vehicle", "trip", "flow")
PERSON_TAGS = ("person", "personFlow")
CONTAINER_TAGS = ("container", "containerFlow")
DEMAND_TAGS = VEHICLE_TAGS + PERSON_TAGS + CONTAINER_TAGS
FLOW_TAGS = ("flow", "personFlow", "containerFlow")

DEFAULT_VTYPES = {"DEFAULT_VEHTYPE": "passenger", "DEFAULT_PEDTYPE": "pedestrian", "DEFAULT_BIKETYPE": "bicycle",
                  "DEFAULT_TAXITYPE": "taxi", "DEFAULT_RAILTYPE": "rail", "DEFAULT_CONTAINERTYPE": "ignoring"}
"""SUMO's built-in vTypes and their vClasses."""

DEFAULT_FLOW_SPAN_S = 86_400.0
"""SUMO's default length of a flow without ``end`` (24 h)."""

RIDING_MODES = ("car", "taxi")
"""personTrip modes in which the person travels in a road vehicle that the demand does not list otherwise."""

_EPS = 1e-9


@dataclass(frozen=True)
class VType:
    """A vehicle type: its SUMO vClass and its ``<param>`` key/values."""

    type_id: str
    vclass: str = DEFAULT_VCLASS
    params: Mapping[str, str] = field(default_factory=dict)


@dataclass(frozen=True)
class FlowRate:
    """How a flow departs (SUMO semantics, times in s). Exactly one way of spacing is set, ``number`` caps it.

    * ``period_s``: fixed spacing (``period``, or ``vehsPerHour``/``perHour`` as 3600/h, or ``number`` alone
      spread evenly over [begin, end));
    * ``poisson_rate_per_s``: ``period="exp(λ)"``, exponential gaps with rate λ;
    * ``probability_per_s``: a Bernoulli draw each second.
    """

    begin_s: float | None
    end_s: float | None
    number: int | None
    period_s: float | None = None
    poisson_rate_per_s: float | None = None
    probability_per_s: float | None = None


@dataclass(frozen=True)
class DemandEntry:
    """One demand element as written in its file.

    ``depart_s`` is the departure of a single entry (None: decided at run time, e.g. ``triggered``); flows have
    ``flow``. ``routes`` are inline routes as (edges, probability); ``route_id`` a named route or distribution;
    ``legs`` are edge sequences SUMO connects by routing (a trip's from/via/to, a person's rides).
    """

    file: Path
    tag: str
    entry_id: str
    type_id: str
    depart_s: float | None = None
    flow: FlowRate | None = None
    route_id: str = ""
    routes: tuple[tuple[tuple[str, ...], float], ...] = ()
    legs: tuple[tuple[str, ...], ...] = ()

    @property
    def is_vehicle(self) -> bool:
        """The entry departs vehicles (``vehicle``, ``trip``, ``flow``)."""
        return self.tag in VEHICLE_TAGS

    @property
    def is_person(self) -> bool:
        """The entry departs persons (``person``, ``personFlow``)."""
        return self.tag in PERSON_TAGS


@dataclass(frozen=True)
class Demand:
    """Everything the demand files define (see the module docstring)."""

    entries: tuple[DemandEntry, ...]
    vtypes: Mapping[str, VType]
    distributions: Mapping[str, tuple[tuple[str, float], ...]]
    """vTypeDistribution id → (member vType id, probability), probabilities summing to 1."""
    routes: Mapping[str, tuple[tuple[tuple[str, ...], float], ...]]
    """route or routeDistribution id → (edges, probability)."""
    files: tuple[Path, ...] = ()
    """Every file read, included files among them."""

    def vtype(self, type_id: str) -> VType:
        """The vType of this id (SUMO's built-in ones included; an unknown id is a passenger car, as in SUMO)."""
        if type_id in self.vtypes:
            return self.vtypes[type_id]
        return VType(type_id, DEFAULT_VTYPES.get(type_id, DEFAULT_VCLASS))

    def type_mix(self, type_id: str) -> tuple[tuple[VType, float], ...]:
        """The vTypes an entry of ``type`` = type_id gets, with their probabilities."""
        if type_id in self.distributions:
            return tuple((self.vtype(m), p) for m, p in self.distributions[type_id])
        return ((self.vtype(type_id), 1.0),)

    def vehicle_classes(self) -> dict[str, set[str]]:
        """vClass → the vType ids of that class that vehicles of the demand can get."""
        out: dict[str, set[str]] = defaultdict(set)
        for entry in self.entries:
            if entry.is_vehicle:
                for vt, p in self.type_mix(entry.type_id):
                    if p > 0:
                        out[vt.vclass].add(vt.type_id)
        return dict(out)


# ------------------------------------------------------------------------------------------ reading
_TIME = re.compile(r"^(?:(\d+):)?(?:(\d+):)?(\d+):(\d+(?:\.\d*)?)$")


def parse_time_s(text: str) -> float | None:
    """A SUMO time value in seconds: ``12.5`` or ``[[D:]H:]M:S``; None for words (``triggered``, ``now``, ...)."""
    text = text.strip()
    try:
        return float(text)
    except ValueError:
        pass
    m = _TIME.match(text)
    if not m:
        return None
    parts = [float(g) if g else 0.0 for g in m.groups()]
    if m.group(2) is None:
        parts = [0.0, parts[0], parts[2], parts[3]]
    days, hours, minutes, seconds = parts
    return ((days * 24 + hours) * 60 + minutes) * 60 + seconds


class _Reader:
    """Collects the demand of several files (one instance per :func:`read_demand`)."""

    def __init__(self) -> None:
        self.entries: list[DemandEntry] = []
        self.vtypes: dict[str, VType] = {}
        self.distributions: dict[str, tuple[tuple[str, float], ...]] = {}
        self.routes: dict[str, tuple[tuple[tuple[str, ...], float], ...]] = {}
        self._seen: dict[Path, None] = {}

    def read(self, path: Path, what: str) -> None:
        path = path.resolve()
        if path in self._seen:
            return
        self._seen[path] = None
        for el in iter_top_level(path, what):
            tag = el.tag
            if tag == "include":
                href = el.attrib.get("href", "")
                if not href:
                    raise ScenarioError(f"{path}: <include> without href")
                self.read(path.parent / href, f"file included by {path.name}")
            elif tag == "vType":
                self._vtype(el)
            elif tag == "vTypeDistribution":
                self._vtype_distribution(path, el)
            elif tag == "route":
                if "id" in el.attrib:
                    self.routes[el.attrib["id"]] = ((tuple(el.attrib.get("edges", "").split()), 1.0),)
            elif tag == "routeDistribution":
                if "id" in el.attrib:
                    self.routes[el.attrib["id"]] = self._route_distribution(path, el)
            elif tag in DEMAND_TAGS:
                self.entries.append(self._entry(path, el))

    def _vtype(self, el: ET.Element) -> None:
        vid = el.attrib.get("id", "")
        params = {p.attrib.get("key", ""): p.attrib.get("value", "") for p in el.findall("param")}
        self.vtypes[vid] = VType(vid, el.attrib.get("vClass", DEFAULT_VCLASS), params)

    def _vtype_distribution(self, path: Path, el: ET.Element) -> None:
        did = el.attrib.get("id", "")
        members: list[tuple[str, float]] = []
        for child in el.findall("vType"):
            self._vtype(child)
            members.append((child.attrib.get("id", ""), _number(path, el, "probability", child.attrib, 1.0)))
        if "vTypes" in el.attrib:
            names = el.attrib["vTypes"].split()
            probs = el.attrib.get("probabilities", "").split()
            try:
                weights = [float(p) for p in probs] if probs else [1.0] * len(names)
            except ValueError:
                raise ScenarioError(f"{path}: vTypeDistribution {did!r}: probabilities {el.attrib['probabilities']!r}"
                                    " are not numbers") from None
            members += list(zip(names, weights))
        self.distributions[did] = _normalised(members)

    def _route_distribution(self, path: Path, el: ET.Element) -> tuple[tuple[tuple[str, ...], float], ...]:
        members: list[tuple[tuple[str, ...], float]] = []
        for child in el.findall("route"):
            edges = tuple(child.attrib.get("edges", "").split())
            if "id" in child.attrib:
                self.routes[child.attrib["id"]] = ((edges, 1.0),)
            if not edges and "refId" in child.attrib:
                edges = next(iter(self.routes.get(child.attrib["refId"], ())), ((), 1.0))[0]
            members.append((edges, _number(path, el, "probability", child.attrib, 1.0)))
        if "routes" in el.attrib:
            names = el.attrib["routes"].split()
            try:
                probs = [float(p) for p in el.attrib.get("probabilities", "").split()] or [1.0] * len(names)
            except ValueError:
                raise ScenarioError(f"{path}: routeDistribution {el.attrib.get('id', '')!r}: probabilities "
                                    f"{el.attrib['probabilities']!r} are not numbers") from None
            for name, p in zip(names, probs):
                members += [(edges, p * q) for edges, q in self.routes.get(name, ())]
        return tuple(_normalised(members))

    def _entry(self, path: Path, el: ET.Element) -> DemandEntry:
        a = el.attrib
        tag = el.tag
        default_type = "DEFAULT_PEDTYPE" if tag in PERSON_TAGS else (
            "DEFAULT_CONTAINERTYPE" if tag in CONTAINER_TAGS else "DEFAULT_VEHTYPE")
        routes: list[tuple[tuple[str, ...], float]] = []
        route = el.find("route")
        if route is not None:
            routes.append((tuple(route.attrib.get("edges", "").split()), 1.0))
        dist = el.find("routeDistribution")
        if dist is not None:
            routes += self._route_distribution(path, dist)
        legs: list[tuple[str, ...]] = []
        if tag in VEHICLE_TAGS and "from" in a and "to" in a:
            legs.append((a["from"], *a.get("via", "").split(), a["to"]))
        elif tag in PERSON_TAGS:
            legs = _person_legs(el)
        flow = _flow_rate(path, el) if tag in FLOW_TAGS else None
        depart = None
        if flow is None:
            depart = parse_time_s(a.get("depart", "0"))
        return DemandEntry(path, tag, a.get("id", ""), a.get("type", default_type), depart, flow,
                           a.get("route", ""), tuple(routes), tuple(legs))


def _normalised(members: Iterable[tuple]) -> tuple:
    members = list(members)
    total = sum(p for _, p in members)
    if total <= 0:
        return tuple((m, 1.0 / len(members)) for m, _ in members) if members else ()
    return tuple((m, p / total) for m, p in members)


def _number(path: Path, el: ET.Element, key: str, attrib: Mapping[str, str], default: float) -> float:
    if key not in attrib:
        return default
    try:
        return float(attrib[key])
    except ValueError:
        raise ScenarioError(f"{path}: {el.tag} {el.attrib.get('id', '')!r}: {key}={attrib[key]!r} is not a "
                            "number") from None


def _flow_rate(path: Path, el: ET.Element) -> FlowRate:
    a = el.attrib
    name = f"{path}: {el.tag} {a.get('id', '')!r}"

    def time(key: str) -> float | None:
        if key not in a:
            return None
        value = parse_time_s(a[key])
        if value is None:
            raise ScenarioError(f"{name}: {key}={a[key]!r} is not a time")
        return value

    begin, end = time("begin"), time("end")
    number = None
    if "number" in a:
        try:
            number = int(float(a["number"]))
        except ValueError:
            raise ScenarioError(f"{name}: number={a['number']!r} is not a number") from None
    period = a.get("period", "").strip()
    if period.startswith("exp(") and period.endswith(")"):
        rate = _positive(name, "period", period[4:-1])
        return FlowRate(begin, end, number, poisson_rate_per_s=rate)
    if period:
        return FlowRate(begin, end, number, period_s=_positive(name, "period", period))
    for key in ("vehsPerHour", "perHour"):
        if key in a:
            return FlowRate(begin, end, number, period_s=3600.0 / _positive(name, key, a[key]))
    if "probability" in a:
        return FlowRate(begin, end, number, probability_per_s=_positive(name, "probability", a["probability"]))
    if number is not None:
        b = begin or 0.0
        e = end if end is not None else b + DEFAULT_FLOW_SPAN_S
        return FlowRate(begin, end, number, period_s=(e - b) / number if number > 0 and e > b else math.inf)
    raise ScenarioError(f"{name}: needs one of period, vehsPerHour, perHour, probability or number")


def _positive(name: str, key: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ScenarioError(f"{name}: {key}={text!r} is not a number") from None
    if not value > 0:
        raise ScenarioError(f"{name}: {key} must be positive, got {text!r}")
    return value


def _person_legs(el: ET.Element) -> list[tuple[str, ...]]:
    """Edge pairs a person travels in a road vehicle: its rides, and its personTrips by car or taxi."""
    legs: list[tuple[str, ...]] = []
    last: str | None = el.attrib.get("from")
    for stage in el:
        a = stage.attrib
        start = a.get("from", last)
        if stage.tag == "walk" and "edges" in a:
            end = a["edges"].split()[-1] if a["edges"].split() else None
        elif stage.tag == "stop":
            end = a.get("edge", a.get("lane", "").rpartition("_")[0] or None) or last
        else:
            end = a.get("to")
        riding = stage.tag == "ride" or (stage.tag == "personTrip" and
                                         any(m in a.get("modes", "").split() for m in RIDING_MODES))
        if riding and start and end:
            legs.append((start, end))
        last = end
    return legs


def read_demand(route_files: Iterable[Path], additional_files: Iterable[Path] = ()) -> Demand:
    """The demand of these files (see the module docstring). Raises ScenarioError naming a file."""
    reader = _Reader()
    for path in additional_files:
        reader.read(path, "additional file")
    for path in route_files:
        reader.read(path, "route file")
    return Demand(tuple(reader.entries), reader.vtypes, reader.distributions, reader.routes, tuple(reader._seen))


# ------------------------------------------------------------------------------------------ statistics
def expected_count(entry: DemandEntry, until_s: float, sim_begin_s: float = 0.0) -> float:
    """Expected departures of one entry at times ≤ ``until_s``.

    A single vehicle or person counts 1 if its ``depart`` ≤ until_s (a departure decided at run time, such as
    ``triggered``, counts). A flow of begin b (default: the simulation begin) and end e (default b + 24 h) departs
    at b, b + p, ... before e with a fixed spacing p; λ·span with ``exp(λ)`` gaps; q·span with probability q per
    second, span = min(e, until_s) − b; at most ``number`` in every case.
    """
    if entry.flow is None:
        return 1.0 if entry.depart_s is None or entry.depart_s <= until_s + _EPS else 0.0
    f = entry.flow
    b = f.begin_s if f.begin_s is not None else sim_begin_s
    e = f.end_s if f.end_s is not None else b + DEFAULT_FLOW_SPAN_S
    t = min(e, until_s)
    if t < b - _EPS:
        return 0.0
    if f.period_s is not None:
        if not math.isfinite(f.period_s):
            count = 1.0
        else:
            before_end = math.ceil((e - b) / f.period_s - _EPS) if e > b else 0
            by_until = math.floor((until_s - b) / f.period_s + _EPS) + 1
            count = float(max(0, min(before_end, by_until)))
    else:
        rate = f.poisson_rate_per_s if f.poisson_rate_per_s is not None else f.probability_per_s
        count = float(rate or 0.0) * max(t - b, 0.0)
    return min(count, float(f.number)) if f.number is not None else count


@dataclass(frozen=True)
class DepartureCounts:
    """Expected departures by role (MODEL 7: CAV, HDV; ``other``: vehicles that are neither) and persons."""

    cav: float
    hdv: float
    other: float
    persons: float


def expected_departures(demand: Demand, marker: RoleMarker, until_s: float, sim_begin_s: float = 0.0
                        ) -> DepartureCounts:
    """Expected departures at times ≤ ``until_s`` by role (:func:`expected_count` per entry, each vehicle's role
    as ``marker`` gives it: the CAV share for random roles, the vType's role otherwise; vTypeDistributions mix)."""
    cav = road = vehicles = persons = 0.0
    for entry in demand.entries:
        if not (entry.is_vehicle or entry.is_person):
            continue
        count = expected_count(entry, until_s, sim_begin_s)
        if count == 0.0:
            continue
        if entry.is_person:
            persons += count
            continue
        vehicles += count
        for vt, p in demand.type_mix(entry.type_id):
            cav += count * p * marker.cav_probability(vt.type_id, vt.vclass)
            road += count * p * is_road_vehicle(vt.vclass)
    return DepartureCounts(cav, road - cav, vehicles - road, persons)


def edge_volumes(demand: Demand, net, until_s: float, sim_begin_s: float = 0.0) -> dict[str, float]:
    """Expected passages of road vehicles per edge up to ``until_s`` (``net``: a sumolib network).

    Each vehicle entry weighs :func:`expected_count` × the share of road vehicles in its vType mix, spread over
    its routes: inline, named, or a route distribution by its probabilities. Trips and flows without a route, and
    persons' rides and car or taxi personTrips (weighted by the number of persons), travel the shortest path
    from ``from`` over ``via`` to ``to``. Entries given by junctions or TAZs have no edges here.
    """
    volumes: dict[str, float] = defaultdict(float)
    paths: dict[tuple[str, ...], tuple[str, ...]] = {}
    for entry in demand.entries:
        if not (entry.is_vehicle or entry.is_person):
            continue
        count = expected_count(entry, until_s, sim_begin_s)
        if entry.is_vehicle:
            count *= sum(p for vt, p in demand.type_mix(entry.type_id) if is_road_vehicle(vt.vclass))
        if count <= 0.0:
            continue
        routes = () if entry.is_person else (entry.routes or demand.routes.get(entry.route_id, ()))
        if not routes:
            routes = tuple((_route_legs(entry, leg, net, paths), 1.0) for leg in entry.legs)
        for edges, p in routes:
            for e in edges:
                volumes[e] += count * p
    return dict(volumes)


def _route_legs(entry: DemandEntry, leg: tuple[str, ...], net, paths: dict) -> tuple[str, ...]:
    if leg in paths:
        return paths[leg]
    out: list[str] = []
    for a, b in zip(leg[:-1], leg[1:]):
        try:
            found, _ = net.getShortestPath(net.getEdge(a), net.getEdge(b))
        except KeyError as exc:
            raise ScenarioError(f"{entry.file}: {entry.tag} {entry.entry_id!r}: edge {exc.args[0]!r} is not in the "
                                "network") from None
        hop = [e.getID() for e in found] if found else [a, b]
        out += hop[1:] if out and hop and out[-1] == hop[0] else hop
    paths[leg] = tuple(out)
    return paths[leg]


def other_traffic_notes(demand: Demand) -> list[str]:
    """One line per vehicle class of the demand that takes no role, per vType whose ``isac.role`` is overruled by
    its class, and one for persons (what the user should know about who is not a CAV or an HDV)."""
    notes = []
    classes = demand.vehicle_classes()
    for vclass in sorted(c for c in classes if not is_road_vehicle(c)):
        types = ", ".join(sorted(classes[vclass]))
        notes.append(f"vehicles of vClass '{vclass}' (vType {types}) are other traffic: SUMO moves them, they "
                     "occlude and RSUs sense them, but they are neither CAVs nor HDVs")
    for vt in demand.vtypes.values():
        if ROLE_PARAM in vt.params and not is_road_vehicle(vt.vclass):
            notes.append(f"vType '{vt.type_id}' carries {ROLE_PARAM} = {vt.params[ROLE_PARAM]} but its vClass "
                         f"'{vt.vclass}' is not a road vehicle: it is other traffic")
    persons = sum(1 for e in demand.entries if e.is_person)
    if persons:
        notes.append(f"{persons} person/personFlow definition(s): SUMO moves the persons (walking, riding), the "
                     "co-simulation does not see them (the traffic snapshot holds vehicles)")
    return notes
