"""Mark each vehicle CAV or HDV (MODEL 7) in one of three ways, on any demand file.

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

    def is_cav(self, vehicle_id: str, vtype_id: str) -> bool:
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

    def describe(self) -> str:
        if self.mode == "param":
            n = sum(self.vtype_roles.values()) if self.vtype_roles else 0
            return f"roles from vType parameter '{ROLE_PARAM}' ({n} CAV vType(s))"
        if self.mode == "pattern":
            return f"CAVs are vTypes matching /{self.pattern}/"
        return f"roles drawn at departure: CAV share {self.cav_share:g} (seed {self.seed})"


def make_role_marker(traffic: TrafficConfig, seed: int, vtype_params: dict[str, dict[str, str]]) -> tuple[RoleMarker, str | None]:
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
