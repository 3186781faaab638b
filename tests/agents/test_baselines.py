"""Each MODEL 12 baseline's defining behaviour, on real views of a scripted co-simulation (fake backend)."""

from __future__ import annotations

import numpy as np
import pytest

from agents.baselines import BASELINES
from agents.policy import make_policy, policy_names
from isac_cosim.config import load_config
from isac_cosim.sim.loop import CoSimulation
from isac_cosim.errors import UserError
from isac_cosim.control.controller import cth_acceleration
from isac_cosim.control.planning import budgeted, stream_capacity
from isac_cosim.traffic.fake import FakeBackend, FakeVehicle
from isac_cosim.traffic.rsus import RsuSite

RSU = [RsuSite("rsu_0", np.array([60.0, 10.0, 15.0]), np.array([1.0, 0.0, 0.0]), "test")]


def views(policy="none", hdv_x=(40.0, 70.0, 20.0, 90.0), hdv_speed=(10.0, 5.0, 12.0, 3.0), overrides=()):
    """One CAV at x = 0 (lane 0, 10 m/s) and HDVs on lane 1 at ``hdv_x`` with ``hdv_speed``."""
    cfg = load_config(None, ["radio.n_resource_units=8", "radio.cluster_size=1", "radio.sense_rus=4",
                             "voi.min_samples=4", *overrides])
    vehicles = [FakeVehicle("cav", True, x_m=0.0, speed_mps=10.0, length_m=4.0)]
    vehicles += [FakeVehicle(f"h{i}", False, x_m=x, lane=1, speed_mps=v, speed_profile=lambda t, v=v: v)
                 for i, (x, v) in enumerate(zip(hdv_x, hdv_speed))]
    sim = CoSimulation(FakeBackend(vehicles, road_m=10_000), RSU, cfg, make_policy(policy, cfg))
    sim.start()
    long_view = sim.prepare_long()
    return sim, long_view, cfg


def requested_ids(view, req):
    return [view.snapshot.ids[view.candidates.rows[0, k]] for k in np.flatnonzero(req[0])]


def test_budget_fits_one_hdv_per_slot_here():
    sim, lv, cfg = views()
    sim.commit_long(make_policy("none", cfg).long_term(lv))
    short = sim.prepare_short(0)
    assert stream_capacity(short) == 8
    req = budgeted(np.where(short.candidates.rows >= 0, 1.0, -np.inf), short)
    assert req.sum() == 1, "4 streams per HDV + 1 per CAV: a second HDV would need 9 > 8"


@pytest.mark.parametrize("name, expected", [("nearest", "h0"), ("ttc", "h3")])
def test_priority_baselines_pick_their_defining_target(name, expected):
    """nearest: the candidate with the smallest distance; ttc: h3 (3 m/s, closing at 7 m/s over an 86 m gap:
    12.3 s) before h1 (5 m/s, closing at 5 m/s over 66 m: 13.2 s)."""
    sim, lv, cfg = views(name)
    policy = BASELINES[name](cfg)
    sim.commit_long(policy.long_term(lv))
    short = sim.prepare_short(0)
    got = requested_ids(short, policy.requests(short))
    c = short.candidates
    if name == "nearest":
        expected = short.snapshot.ids[c.rows[0, np.argmin(np.where(c.rows[0] >= 0, c.distance_m[0], np.inf))]]
    assert got == [expected]


def test_ttc_orders_by_closing_ttc():
    sim, lv, cfg = views("ttc")
    c = lv.candidates
    ttc = {lv.snapshot.ids[r]: t for r, t in zip(c.rows[0], c.ttc_s[0]) if r >= 0}
    assert ttc["h3"] == pytest.approx((90 - 0 - 4.0) / 7.0, rel=1e-6) and np.isinf(ttc["h2"]), "h2 is faster"
    policy = BASELINES["ttc"](cfg)
    sim.commit_long(policy.long_term(lv))
    short = sim.prepare_short(0)
    assert requested_ids(short, policy.requests(short)) == [min(ttc, key=ttc.get)]


def test_aoi_serves_the_oldest_information_first_and_rotates():
    sim, lv, cfg = views("aoi")
    policy = BASELINES["aoi"](cfg)
    sim.commit_long(policy.long_term(lv))
    served = []
    for t in range(4):
        short = sim.prepare_short(t)
        req = policy.requests(short)
        served += requested_ids(short, req)
        sim.commit_short(req, policy.radio_plan(short, req))
    assert len(set(served)) == 4, f"every HDV once before any repeats: {served}"


def test_all_requests_every_candidate_and_random_is_seeded():
    sim, lv, cfg = views("all")
    policy = BASELINES["all"](cfg)
    sim.commit_long(policy.long_term(lv))
    short = sim.prepare_short(0)
    assert policy.requests(short).sum() == (short.candidates.rows >= 0).sum() == 4
    draws = []
    for seed in (1, 1, 2):
        p = BASELINES["random"](cfg)
        p.reset(seed)
        draws.append(tuple(tuple(requested_ids(short, p.requests(short))) for _ in range(12)))
    assert all(len(d) == 1 for d in draws[0]), "one random pair per CAV and slot (equal split)"
    assert draws[0] == draws[1], "same seed, same sequence of requests"
    assert draws[2] != draws[0], "another seed, another sequence (12 draws of 4 candidates: equal with p = 6e-8)"
    assert len(set(draws[0])) > 1, "redrawn every short-term slot"


def test_none_and_genie_make_no_requests_and_genie_sees_the_truth():
    """An HDV 26 m ahead in the CAV's lane, slower and braking, beyond a 20 m on-board range: ``none`` does not know
    it and cruises, while ``genie`` applies the CTH law to the true gap, speed and acceleration."""
    cfg = load_config(None, ["radio.n_resource_units=8", "radio.cluster_size=1", "perception.onboard_range_m=20"])
    vehicles = [FakeVehicle("cav", True, x_m=0.0, speed_mps=10.0, length_m=4.0),
                FakeVehicle("lead", False, x_m=30.0, speed_mps=6.0, length_m=4.0,
                            speed_profile=lambda t: max(6.0 - 2.0 * t, 0.0))]
    sim = CoSimulation(FakeBackend(vehicles, road_m=10_000), RSU, cfg, make_policy("genie", cfg))
    sim.start()
    sim.step()
    lv = sim.prepare_long()
    snap, row = lv.snapshot, lv.cav_rows
    lead = snap.leader_index[row[0]]
    assert lead >= 0 and snap.gap_m[row[0]] > cfg.perception.onboard_range_m and np.isnan(lv.leader.gap_m[0])
    genie, none = BASELINES["genie"](cfg), BASELINES["none"](cfg)
    u_genie = genie.long_term(lv).u_mps2
    u_none = none.long_term(lv).u_mps2
    expected = cth_acceleration(snap.gap_m[row], snap.speed_mps[row], snap.speed_mps[[lead]], snap.accel_mps2[[lead]],
                                snap.allowed_speed_mps[row], cfg.safety, cfg.traffic.dynamics)
    assert snap.accel_mps2[lead] == pytest.approx(-2.0), "the truth the genie reads includes the braking"
    np.testing.assert_allclose(u_genie, expected, rtol=0, atol=1e-12)
    cruise = cfg.safety.cruise_gain * (snap.allowed_speed_mps[row] - snap.speed_mps[row])
    np.testing.assert_allclose(u_none, np.clip(cruise, cfg.traffic.dynamics.accel_min_mps2,
                                               cfg.traffic.dynamics.accel_max_mps2), atol=1e-12)
    assert u_genie[0] < u_none[0], "knowing the slower leader, the genie accelerates less"
    sim.commit_long(none.long_term(lv))
    short = sim.prepare_short(0)
    assert not genie.requests(short).any() and not none.requests(short).any()


def test_voi_requests_only_selected_candidates():
    sim, lv, cfg = views("voi", overrides=["voi.threshold_bits=1e9"])
    policy = BASELINES["voi"](cfg)
    sim.commit_long(policy.long_term(lv))
    short = sim.prepare_short(0)
    assert not policy.requests(short).any(), "nothing reaches an absurd DL_th"


def test_unknown_policy_is_a_user_error():
    with pytest.raises(UserError, match="unknown policy 'magic'"):
        make_policy("magic", load_config())
    assert {"none", "nearest", "voi", "all", "random", "aoi", "ttc", "genie"} <= set(policy_names())
