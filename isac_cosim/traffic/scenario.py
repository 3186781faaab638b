"""Read a user's SUMO scenario: the ``.sumocfg``, its files, a demand swap, RSU placement and CAV/HDV marking.

:func:`load_scenario` works on any valid ``.sumocfg``: it resolves the net, route and additional files relative
to the configuration, validates that each exists and parses as XML, applies ``--route-files`` (which replaces the
demand), and places the RSUs (``traffic/rsus.py``) and the role marking (``traffic/roles.py``). What it decided on
the user's behalf (automatic RSUs, a random CAV share) is listed in ``Scenario.notes``, which the CLI prints.
Errors are :class:`ScenarioError` with one line naming the file and what to fix.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Iterator, Sequence

from isac_cosim.config import TrafficConfig
from isac_cosim.errors import ScenarioError

DEMAND_TAGS = ("vehicle", "flow", "trip")


def parse_xml(path: Path, what: str) -> ET.Element:
    """Parse an XML file or raise a one-line ScenarioError naming it."""
    if not path.is_file():
        raise ScenarioError(f"{path}: {what} not found")
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ScenarioError(f"{path}: malformed XML ({exc}); fix the file or regenerate it") from None
    except OSError as exc:
        raise ScenarioError(f"{path}: cannot read the {what} ({exc.strerror})") from None


def _options(root: ET.Element) -> dict[str, str]:
    """Flatten a SUMO configuration: ``<section><option value=.../></section>`` → {option: value}."""
    out: dict[str, str] = {}
    for section in root:
        for opt in section:
            if "value" in opt.attrib:
                out[opt.tag] = opt.attrib["value"]
        if "value" in section.attrib:
            out[section.tag] = section.attrib["value"]
    return out


def _split_files(value: str, base: Path) -> tuple[Path, ...]:
    return tuple((base / p.strip()).resolve() for p in value.replace(" ", ",").split(",") if p.strip())


def _as_float(options: dict[str, str], key: str, cfg: Path) -> float | None:
    if key not in options:
        return None
    try:
        return float(options[key])
    except ValueError:
        raise ScenarioError(f"{cfg}: <{key} value={options[key]!r}> is not a number") from None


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
    notes: list[str] = field(default_factory=list, compare=False)

    @property
    def input_files(self) -> tuple[Path, ...]:
        """Every file the run reads (hashed into the manifest)."""
        return (self.sumocfg, self.net_file, *self.route_files, *self.additional_files)

    @cached_property
    def net(self):  # noqa: ANN201 - sumolib.net.Net
        """The road network through sumolib (read lazily: only RSU placement and perception need it)."""
        import sumolib

        try:
            return sumolib.net.readNet(str(self.net_file), withInternal=False)
        except Exception as exc:  # sumolib raises bare Exceptions for bad networks
            raise ScenarioError(f"{self.net_file}: not a readable SUMO network ({exc})") from None

    def demand_elements(self) -> Iterator[tuple[Path, ET.Element, ET.Element]]:
        """(file, root, element) for each vehicle, flow or trip in the route files (top level)."""
        for path in self.route_files:
            root = parse_xml(path, "route file")
            for el in root:
                if el.tag in DEMAND_TAGS:
                    yield path, root, el

    def vtype_params(self) -> dict[str, dict[str, str]]:
        """vType id → its ``<param>`` key/values, from route and additional files."""
        out: dict[str, dict[str, str]] = {}
        for path in (*self.route_files, *self.additional_files):
            root = parse_xml(path, "route file" if path in self.route_files else "additional file")
            for vt in root.iter("vType"):
                out[vt.attrib.get("id", "")] = {p.attrib.get("key", ""): p.attrib.get("value", "")
                                                for p in vt.findall("param")}
        return out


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
    parse_xml(net_file, "network file")
    for p in routes:
        parse_xml(p, "route file")
    for p in additional:
        parse_xml(p, "additional file")
    scenario = Scenario(
        sumocfg=cfg, net_file=net_file, route_files=routes, additional_files=additional,
        step_length_s=_as_float(options, "step-length", cfg),
        begin_s=_as_float(options, "begin", cfg) or 0.0,
        end_s=_as_float(options, "end", cfg),
        sumocfg_lateral_resolution_m=_as_float(options, "lateral-resolution", cfg),
    )
    if scenario.step_length_s is not None and scenario.step_length_s <= 0:
        raise ScenarioError(f"{cfg}: <step-length> must be positive")
    if not routes:
        raise ScenarioError(f"{cfg}: no demand: the configuration has no <route-files>; pass --route-files A.rou.xml")
    if next(scenario.demand_elements(), None) is None:
        names = ",".join(p.name for p in routes)
        raise ScenarioError(f"{names}: empty demand (no <vehicle>, <flow> or <trip>); add vehicles or pass "
                            "--route-files with a non-empty demand file")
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
