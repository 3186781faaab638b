"""The libsumo backend: realised CAV motion vs MODEL 7, HDVs reacting to CAVs, determinism (needs SUMO)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from isac_cosim.config import Config
from isac_cosim.traffic.kinematics import CavDynamics
from isac_cosim.traffic.roles import make_role_marker
from isac_cosim.traffic.scenario import load_scenario
from isac_cosim.traffic.sumo import SumoBackend
from scenario_paths import TINY

pytestmark = pytest.mark.sumo

ROUTES = """<routes>
    <vType id="cav" length="4.0" accel="2.6" decel="4.5" sigma="0.0"><param key="isac.role" value="CAV"/></vType>
    <vType id="hdv" length="4.5" accel="2.6" decel="4.5" sigma="0.0"><param key="isac.role" value="HDV"/></vType>
    <route id="r" edges="AB"/>
    <vehicle id="c0" type="cav" route="r" depart="0" departLane="0" departSpeed="8" departPos="60"/>
    <vehicle id="h0" type="hdv" route="r" depart="0" departLane="0" departSpeed="8" departPos="35"/>
</routes>
"""


def backend(tmp_path, seed=1, routes=ROUTES, lateral=4.0):
    rou = tmp_path / "pair.rou.xml"
    rou.write_text(routes)
    sc = load_scenario(TINY, [str(rou)])
    roles, _ = make_role_marker(Config().traffic, seed, sc.vtype_params())
    return SumoBackend(sc, roles, seed=seed, step_length_s=0.1, lateral_resolution_m=lateral)


def drive(be, commands, steps):
    """Apply (u, α) = commands(k) to c0 for ``steps`` long-term slots; returns (sumo, model) histories."""
    dyn = CavDynamics(Config().traffic.dynamics)
    snap = be.start()
    sumo, model = [], []
    for k in range(steps):
        i = int(np.flatnonzero(snap.ids == "c0")[0])
        u, a = commands(k)
        _, v_end, dq = dyn.advance(["c0"], snap.speed_mps[[i]], snap.lateral_offset_m[[i]], snap.accel_mps2[[i]],
                                   np.array([u]), np.array([a]), 0.1, 10)
        model.append((v_end[0], snap.lateral_offset_m[i] + dq[0]))
        be.apply(["c0"], v_end, dq)
        snap = be.step()
        j = int(np.flatnonzero(snap.ids == "c0")[0])
        h = int(np.flatnonzero(snap.ids == "h0")[0])
        centre_gap = snap.pos_m[j, 0] - snap.pos_m[h, 0] - 0.5 * (snap.length_m[j] + snap.length_m[h])
        sumo.append((snap.speed_mps[j], snap.lateral_offset_m[j], snap.speed_mps[h], snap.accel_mps2[j],
                     centre_gap, snap.lane_id[h] == snap.lane_id[j]))
    return np.array(sumo, dtype=object), np.array(model)


def test_realised_cav_motion_matches_the_model(tmp_path):
    """Tolerance: speed 1e-6 m/s (setSpeed is exact while SUMO's safety layer is inactive), lateral offset
    1e-3 m while the CAV stays inside its lane; realised acceleration = Δspeed/Δ."""
    with backend(tmp_path) as be:
        sumo, model = drive(be, lambda k: (1.0 if k < 15 else -2.0, 0.01 if k < 10 else -0.01), 25)
    speed = sumo[:, 0].astype(float)
    np.testing.assert_allclose(speed, model[:, 0], atol=1e-6)
    np.testing.assert_allclose(sumo[:, 1].astype(float), model[:, 1], atol=1e-3)
    assert np.abs(model[:, 1]).max() > 0.02, "the steering moved the CAV laterally"
    np.testing.assert_allclose(sumo[1:, 3].astype(float), np.diff(speed) / 0.1, atol=1e-6)


def test_hdv_reacts_to_a_braking_cav(tmp_path):
    with backend(tmp_path) as be:
        sumo, _ = drive(be, lambda k: (-3.0, 0.0), 30)
    hdv_speed = sumo[:, 2].astype(float)
    assert all(sumo[:, 5]), "the HDV stays behind the CAV in its lane"
    assert hdv_speed[-1] < hdv_speed[0] - 2.0, "the HDV brakes behind the braking CAV"
    assert np.all(sumo[:, 4].astype(float) > 1.0), "and keeps a gap"


def snapshots(seed, steps=120):
    sc = load_scenario(TINY)
    roles, _ = make_role_marker(Config().traffic, seed, sc.vtype_params())
    out = []
    with SumoBackend(sc, roles, seed=seed, step_length_s=0.1, lateral_resolution_m=0.8) as be:
        out.append(be.start())
        for _ in range(steps):
            out.append(be.step())
    return out


def test_same_seed_gives_identical_snapshots():
    a, b = snapshots(3), snapshots(3)
    assert len(a) == len(b)
    for sa, sb in zip(a, b):
        for f in dataclasses.fields(sa):
            va, vb = getattr(sa, f.name), getattr(sb, f.name)
            if isinstance(va, np.ndarray):
                same = np.array_equal(va, vb, equal_nan=va.dtype.kind == "f")
                assert va.dtype == vb.dtype and same, f.name
            else:
                assert va == vb, f.name
    assert max(s.n_vehicles for s in a) >= 8


def test_snapshot_contents_are_physical():
    snaps = snapshots(0, steps=150)
    last = snaps[-1]
    cav = last.is_cav
    assert cav.any() and (~cav).any()
    assert np.all(last.speed_mps >= 0)
    ahead = last.leader_index[cav]
    rows = np.flatnonzero(cav)[ahead >= 0]
    lead = last.leader_index[rows]
    assert np.all(last.lane_id[rows] == last.lane_id[lead]), "leader is in the same lane"
    assert np.all(last.pos_m[lead, 0] > last.pos_m[rows, 0]), "leader is ahead"
    centre_gap = last.pos_m[lead, 0] - last.pos_m[rows, 0] - 0.5 * (last.length_m[lead] + last.length_m[rows])
    np.testing.assert_allclose(last.gap_m[rows], centre_gap, atol=1e-6)
    departed = {v for s in snaps for v in s.events.departed}
    arrived = {v for s in snaps for v in s.events.arrived}
    assert departed >= set(last.ids.tolist()) and not (arrived & set(last.ids.tolist()))
