"""MODEL 7.2 and 7.5 on SUMO itself: SUMO executes the CAVs' commands without correcting them, and collisions are
counted once per event, as SUMO's own ``--collision-output`` lists them."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from agents.policy import make_policy, policy_names
from isac_cosim.config import load_config
from isac_cosim.safety import COLLISION_TYPES
from isac_cosim.sim.loop import CoSimulation
from isac_cosim.sim.types import Controls, RadioPlan
from isac_cosim.traffic.setup import make_backend, prepare
from scenario_paths import TINY


class Reckless:
    """Full throttle, no requests: CAVs run into their leaders (SUMO must not stop them)."""

    name = "reckless"

    def reset(self, seed: int) -> None:
        pass

    def long_term(self, view):
        n = view.cav_rows.size
        return Controls(np.full(n, 3.0), np.zeros(n))

    def requests(self, view):
        return np.zeros(view.candidates.rows.shape, bool)

    def radio_plan(self, view, requests):
        n = view.snapshot.n_vehicles
        return RadioPlan(np.zeros(n, np.int64), np.zeros(n))


def sumo_events(path) -> list[tuple[str, str, str]]:
    """SUMO's collision-output as events: (class, involvement, pair), a pair reported in consecutive steps once."""
    rows = [(float(c.get("time")), frozenset((c.get("collider"), c.get("victim"))), c.get("type"),
             c.get("colliderType"), c.get("victimType")) for c in ET.parse(path).getroot().iter("collision")]
    last: dict[frozenset, float] = {}
    events = []
    for time_s, pair, kind, type_a, type_b in sorted(rows, key=lambda r: r[0]):
        if pair not in last or time_s - last[pair] > 0.1 + 1e-6:
            n_cav = sum(t.split("@")[0] == "cav" for t in (type_a, type_b))
            events.append((COLLISION_TYPES.get(kind, "other"), ("hdv_hdv", "cav_hdv", "cav_cav")[n_cav], pair))
        last[pair] = time_s
    return events


def test_collisions_are_counted_once_per_event_as_sumo_lists_them(tmp_path):
    out = tmp_path / "collisions.xml"
    cfg = load_config(None, [f"traffic.sumo_args=[--collision-output, {out}]"])
    run = prepare(TINY, cfg, duration_s=30.0)
    sim = CoSimulation(make_backend(run), run.rsus, cfg, Reckless())
    try:
        m = sim.run(30.0)
    finally:
        sim.backend.close()
    events = sumo_events(out)
    assert len(events) >= 5, "the reckless CAVs must collide for this test to mean anything"
    assert m["collisions"] == len(events)
    for cls in ("rear_end", "lateral", "junction", "other"):
        assert m[f"collisions_{cls}"] == sum(e[0] == cls for e in events), cls
    for who in ("cav_hdv", "cav_cav", "hdv_hdv"):
        assert m[f"collisions_{who}"] == sum(e[1] == who for e in events), who
    assert m["collisions_per_veh_h"] == pytest.approx(m["collisions"] / (sim.stats.vehicle_seconds / 3600.0))


@pytest.mark.parametrize("policy", policy_names())
def test_sumo_never_overrides_a_baselines_cavs_on_tiny(policy):
    """MODEL 7.2: the speed and lateral position SUMO realises are the commanded ones (override ratio < 1 %)."""
    cfg = load_config()
    run = prepare(TINY, cfg, duration_s=15.0)
    sim = CoSimulation(make_backend(run), run.rsus, cfg, make_policy(policy, cfg))
    try:
        m = sim.run(15.0)
    finally:
        sim.backend.close()
    assert sim.stats.override_checked > 100
    assert m["sumo_override_ratio"] < 0.01
