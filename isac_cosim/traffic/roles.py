"""Mark each vehicle CAV or HDV (MODEL 7) in one of three ways, on any demand file.

Roles belong to motor road vehicles: the SUMO vehicle classes in :data:`ROAD_VEHICLE_CLASSES`. Every other
vehicle (rail, tram, bicycle, pedestrian, ship, ...) is *other traffic*: SUMO moves it, it occludes and RSUs can
sense it, but it makes no decisions and is never a CAV (in the snapshot it is a non-CAV row, told apart from HDVs
by its ``vclass``). Among road vehicles:

* ``param``: the vType parameter ``isac.role`` (``CAV`` or ``HDV``; vTypes without it are HDVs);
* ``pattern``: a regular expression matched (``re.search``) against the vType id;
* ``random``: a seeded draw at departure with probability ``cav_share``. The draw is a hash of (seed, SUMO id),
  so a vehicle's role does not depend on the order in which vehicles depart or on anything else in the run.

``auto`` picks ``param`` if any vType in the route or additional files carries ``isac.role``, else ``pattern``
if one is configured, else ``random``.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass

from isac_cosim.config import TrafficConfig
from isac_cosim.errors import ConfigError

ROLE_PARAM = "isac.role"

ROAD_VEHICLE_CLASSES = frozenset({
    "passenger", "private", "taxi", "hov", "bus", "coach", "truck", "trailer", "delivery", "emergency", "authority",
    "army", "vip", "motorcycle", "moped", "evehicle", "custom1", "custom2"})
"""SUMO vClasses that can be CAVs or HDVs: motor vehicles on roads. ``custom1``/``custom2`` are included because
scenarios use them for special road vehicles (automated cars among them); ``ignoring``, ``bicycle``, ``scooter``,
``pedestrian``, ``wheelchair``, the rail classes, ``ship``, ``cable_car``, ``aircraft``, ``drone`` and
``container`` are other traffic."""

DEFAULT_VCLASS = "passenger"
"""SUMO's vClass of a vType that sets none."""


def is_road_vehicle(vclass: str) -> bool:
    """Whether vehicles of this SUMO vClass take the CAV or HDV role."""
    return vclass in ROAD_VEHICLE_CLASSES


def uniform_from_id(seed: int, vehicle_id: str) -> float:
    """A uniform number in [0, 1) fixed by (seed, vehicle id)."""
    digest = hashlib.blake2b(f"{seed}\x1f{vehicle_id}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") / 2.0**64


@dataclass
class RoleMarker:
    """Decides the role of a departing vehicle from its SUMO id and vType id."""

    mode: str
    seed: int = 0
    cav_share: float = 0.5
    pattern: str = ""
    vtype_roles: dict[str, bool] | None = None

    def __post_init__(self) -> None:
        self._regex = re.compile(self.pattern) if self.mode == "pattern" else None

    def is_cav(self, vehicle_id: str, vtype_id: str, vclass: str = DEFAULT_VCLASS) -> bool:
        """The role of a departing vehicle: True = CAV. Vehicles that are not road vehicles are never CAVs."""
        if not is_road_vehicle(vclass):
            return False
        if self.mode == "param":
            roles = self.vtype_roles or {}
            if vtype_id in roles:
                return roles[vtype_id]
            base = vtype_id.split("@")[0]
            return roles.get(base, False)
        if self.mode == "pattern":
            assert self._regex is not None
            return self._regex.search(vtype_id) is not None
        return uniform_from_id(self.seed, vehicle_id) < self.cav_share

    def cav_probability(self, vtype_id: str, vclass: str = DEFAULT_VCLASS) -> float:
        """The probability that a vehicle of this vType is a CAV (before its id is known): the share for random
        roles, 0 or 1 otherwise."""
        if not is_road_vehicle(vclass):
            return 0.0
        if self.mode == "random":
            return self.cav_share
        return 1.0 if self.is_cav("", vtype_id, vclass) else 0.0

    def describe(self) -> str:
        """One line saying how CAVs are marked (vType parameter, vType pattern or random share), for the run's
        notes."""
        if self.mode == "param":
            n = sum(self.vtype_roles.values()) if self.vtype_roles else 0
            return f"roles from vType parameter '{ROLE_PARAM}' ({n} CAV vType(s))"
        if self.mode == "pattern":
            return f"CAVs are vTypes matching /{self.pattern}/"
        return f"roles drawn at departure: CAV share {self.cav_share:g} (seed {self.seed})"


def make_role_marker(traffic: TrafficConfig, seed: int,
                     vtype_params: dict[str, dict[str, str]]) -> tuple[RoleMarker, str | None]:
    """Build the marker for the configured mode. Returns (marker, note about a default applied, or None)."""
    roles = {vt: p[ROLE_PARAM].strip().upper() == "CAV" for vt, p in vtype_params.items() if ROLE_PARAM in p}
    mode = traffic.role_mode
    note = None
    if mode == "auto":
        if roles:
            mode = "param"
        elif traffic.cav_vtype_pattern:
            mode = "pattern"
        else:
            mode = "random"
            note = (f"no vType carries '{ROLE_PARAM}' and no traffic.cav_vtype_pattern is set: CAVs are drawn at "
                    f"random with traffic.cav_share = {traffic.cav_share:g}")
    if mode == "param" and not roles:
        note = f"traffic.role_mode is 'param' but no vType carries '{ROLE_PARAM}': every vehicle is an HDV"
    if mode == "pattern":
        if not traffic.cav_vtype_pattern:
            raise ConfigError("traffic.cav_vtype_pattern: expected a regular expression when traffic.role_mode is "
                              "'pattern', got ''")
        try:
            re.compile(traffic.cav_vtype_pattern)
        except re.error as exc:
            raise ConfigError(f"traffic.cav_vtype_pattern: expected a regular expression, got "
                              f"{traffic.cav_vtype_pattern!r} ({exc})") from None
    return RoleMarker(mode, seed, traffic.cav_share, traffic.cav_vtype_pattern, roles), note
