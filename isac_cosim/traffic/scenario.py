"""Read a user's SUMO scenario: the ``.sumocfg``, its files and a demand swap.

:func:`load_scenario` works on any valid ``.sumocfg``: it resolves the net, route and additional files relative
to the configuration (comma-separated, as SUMO reads them), checks that each exists and is well-formed XML, plain
or gzipped (``traffic/xmlio.py``), applies ``--route-files`` (which replaces the route files, as in SUMO), and
finds the demand wherever SUMO finds it: route files and additional files (``traffic/demand.py``). Options for
sumo-gui (the ``gui_only`` section) are dropped: SUMO runs headless from a copy without them
(``traffic/headless.py``). What it decided on the user's behalf is listed in ``Scenario.notes``, which the run
prints at start-up and writes into its manifest. Errors are :class:`ScenarioError` with one line naming the file
and what to fix. RSU placement and role marking build on it (``traffic/rsus.py``, ``traffic/roles.py``).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from isac_cosim.config import TrafficConfig
from isac_cosim.errors import ScenarioError
from isac_cosim.traffic.demand import Demand, parse_time_s, read_demand
from isac_cosim.traffic.headless import GUI_SECTION, gui_options
from isac_cosim.traffic.roadmap import RoadMap
from isac_cosim.traffic.xmlio import check_xml, parse_xml


def _options(root: ET.Element) -> dict[str, str]:
    """Flatten a SUMO configuration: ``<section><option value=.../></section>`` → {option: value} (gui_only
    excluded)."""
    out: dict[str, str] = {}
    for section in root:
        if section.tag == GUI_SECTION:
            continue
        for opt in section:
            if "value" in opt.attrib:
                out[opt.tag] = opt.attrib["value"]
        if "value" in section.attrib:
            out[section.tag] = section.attrib["value"]
    return out


def _split_files(value: str, base: Path) -> tuple[Path, ...]:
    """A SUMO file list (comma-separated; a name may contain spaces) resolved against the configuration's folder."""
    return tuple((base / p.strip()).resolve() for p in value.split(",") if p.strip())


def _as_float(options: dict[str, str], key: str, cfg: Path) -> float | None:
    """A number option of the configuration; times may also be written ``[[D:]H:]M:S``, as SUMO allows."""
    if key not in options:
        return None
    value = parse_time_s(options[key])
    if value is None:
        raise ScenarioError(f"{cfg}: <{key} value={options[key]!r}> is not a number")
    return value


@dataclass(frozen=True)
class Scenario:
    """A SUMO scenario resolved for one run."""

    sumocfg: Path
    net_file: Path
    route_files: tuple[Path, ...]
    additional_files: tuple[Path, ...]
    step_length_s: float | None
    """The .sumocfg's <step-length>, None if it sets none."""
    begin_s: float
    end_s: float | None
    sumocfg_lateral_resolution_m: float | None
    gui_options: tuple[str, ...] = ()
    """Options of the .sumocfg's gui_only section, dropped: SUMO starts from a headless copy (traffic/headless.py)."""
    notes: list[str] = field(default_factory=list, compare=False)

    @property
    def input_files(self) -> tuple[Path, ...]:
        """Every file the run reads (hashed into the manifest): files included by the demand files too."""
        listed = (self.sumocfg, self.net_file, *self.route_files, *self.additional_files)
        return listed + tuple(p for p in self.demand.files if p not in listed)

    @cached_property
    def net(self):
        """The road network through sumolib (read lazily: only RSU placement and perception need it)."""
        import sumolib

        try:
            return sumolib.net.readNet(str(self.net_file), withInternal=False)
        except Exception as exc:  # sumolib raises bare Exceptions for bad networks
            raise ScenarioError(f"{self.net_file}: not a readable SUMO network ({exc})") from None

    @cached_property
    def road_map(self) -> RoadMap:
        """Lane directions by position (``traffic/roadmap.py``), from the network with its junction lanes."""
        import sumolib

        try:
            net = sumolib.net.readNet(str(self.net_file), withInternal=True)
        except Exception as exc:  # sumolib raises bare Exceptions for bad networks
            raise ScenarioError(f"{self.net_file}: not a readable SUMO network ({exc})") from None
        return RoadMap.from_net(net)

    @cached_property
    def demand(self) -> Demand:
        """The demand of the route and additional files (``traffic/demand.py``), read once."""
        return read_demand(self.route_files, self.additional_files)

    def vtype_params(self) -> dict[str, dict[str, str]]:
        """vType id → its ``<param>`` key/values, from route and additional files."""
        return {vid: dict(vt.params) for vid, vt in self.demand.vtypes.items()}


def load_scenario(sumocfg: str | Path, route_files: Sequence[str | Path] | None = None) -> Scenario:
    """Resolve a ``.sumocfg``; ``route_files`` (if given) replaces its demand. Raises ScenarioError."""
    cfg = Path(sumocfg).resolve() if Path(sumocfg).exists() else Path(sumocfg)
    if cfg.suffix not in (".sumocfg", ".xml", ".cfg"):
        raise ScenarioError(f"{cfg}: expected a SUMO configuration (.sumocfg)")
    root = parse_xml(cfg, "SUMO configuration")
    if root.tag not in ("configuration", "sumoConfiguration"):
        raise ScenarioError(f"{cfg}: root element is <{root.tag}>, expected <configuration>")
    options = _options(root)
    base = cfg.parent
    if not options.get("net-file"):
        raise ScenarioError(f"{cfg}: no <net-file> in <input>; add <net-file value=\"my.net.xml\"/>")
    net_file = _split_files(options["net-file"], base)[0]
    if route_files:
        routes = tuple(Path(p).resolve() for p in route_files)
    else:
        routes = _split_files(options.get("route-files", ""), base)
    additional = _split_files(options.get("additional-files", ""), base)
    check_xml(net_file, "network file")
    dropped = gui_options(root)
    scenario = Scenario(
        sumocfg=cfg, net_file=net_file, route_files=routes, additional_files=additional,
        step_length_s=_as_float(options, "step-length", cfg),
        begin_s=_as_float(options, "begin", cfg) or 0.0,
        end_s=_as_float(options, "end", cfg),
        sumocfg_lateral_resolution_m=_as_float(options, "lateral-resolution", cfg),
        gui_options=dropped,
        notes=[f"dropped the sumo-gui option <{name}> of the .sumocfg's gui_only section: SUMO runs headless "
               "(from a copy of the configuration without that section)" for name in dropped],
    )
    if scenario.step_length_s is not None and scenario.step_length_s <= 0:
        raise ScenarioError(f"{cfg}: <step-length> must be positive")
    if not scenario.demand.entries:
        if not routes:
            raise ScenarioError(f"{cfg}: no demand: the configuration has no <route-files> and its additional files "
                                "hold no vehicles, trips, flows or persons; pass --route-files A.rou.xml")
        names = ",".join(p.name for p in routes)
        raise ScenarioError(f"{names}: empty demand (no <vehicle>, <trip>, <flow>, <person> or <personFlow>, also "
                            "not in the additional files); add some or pass --route-files with a non-empty demand file")
    return scenario


DEFAULT_LONG_SLOT_S = 0.1


def long_slot_s(scenario: Scenario, configured_s: float | None) -> float:
    """Δ (MODEL 1): the configured value, else the .sumocfg step length, else 0.1 s."""
    return configured_s or scenario.step_length_s or DEFAULT_LONG_SLOT_S


def effective_lateral_resolution(scenario: Scenario, traffic: TrafficConfig) -> float | None:
    """The sublane resolution SUMO runs with: the configured one, else the .sumocfg's (None = no sublanes)."""
    if traffic.lateral_resolution_m > 0:
        return traffic.lateral_resolution_m
    return scenario.sumocfg_lateral_resolution_m
