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


def views(policy="none", hdv_x=(40.0, 70.0, 20.0, 90.0), hdv_speed=(10.0, 5.0, 12.0, 3.0), overrides=(), warm_s=0.0):
    """One CAV at x = 0 (lane 0, 10 m/s) and HDVs on lane 1 at ``hdv_x`` with ``hdv_speed``, after ``warm_s`` of
    the ``all`` policy (which gets the network a track of every HDV)."""
    cfg = load_config(None, ["radio.n_resource_units=8", "radio.cluster_size=1", "radio.sense_rus=4",
                             "voi.min_samples=4", *overrides])
    vehicles = [FakeVehicle("cav", True, x_m=0.0, speed_mps=10.0, length_m=4.0)]
    vehicles += [FakeVehicle(f"h{i}", False, x_m=x, lane=1, speed_mps=v, speed_profile=lambda t, v=v: v)
                 for i, (x, v) in enumerate(zip(hdv_x, hdv_speed))]
    sim = CoSimulation(FakeBackend(vehicles, road_m=10_000), RSU, cfg, make_policy("all", cfg))
    sim.start()
    if warm_s:
        sim.run(warm_s)  # `all` senses every candidate: the network has tracks (the TTCs are its estimates)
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


@pytest.mark.parametrize("name", ["nearest", "ttc"])
def test_priority_baselines_pick_their_defining_target(name):
    """nearest: the candidate with the smallest gap; ttc: the smallest closing TTC (the network's estimates)."""
    sim, lv, cfg = views(name, warm_s=1.0)
    policy = BASELINES[name](cfg)
    sim.commit_long(policy.long_term(lv))
    short = sim.prepare_short(0)
    got = requested_ids(short, policy.requests(short))
    c = short.candidates
    key = c.distance_m[0] if name == "nearest" else np.where(np.isfinite(c.ttc_s[0]), c.ttc_s[0], np.inf)
    expected = short.snapshot.ids[c.rows[0, np.argmin(np.where(c.rows[0] >= 0, key, np.inf))]]
    assert got == [expected]


def test_ttc_orders_by_the_networks_closing_ttc():
    """After 3 s of `all`, every HDV is known (on-board or reported): the TTCs of the closing ones match the truth's
    within 10 %, the faster ones are not closing; ttc requests the most critical one."""
    sim, lv, cfg = views("ttc", warm_s=3.0)
    c, snap = lv.candidates, lv.snapshot
    cav = lv.cav_rows[0]
    ttc = {snap.ids[r]: t for r, t in zip(c.rows[0], c.ttc_s[0]) if r >= 0}
    closing = 0
    for vid in ("h0", "h1", "h2", "h3"):
        row = int(np.flatnonzero(snap.ids == vid)[0])
        gap = snap.pos_m[row, 0] - snap.pos_m[cav, 0] - 0.5 * (snap.length_m[row] + snap.length_m[cav])
        dv = snap.speed_mps[cav] - snap.speed_mps[row]
        if dv > 0.3:
            assert ttc[vid] == pytest.approx(gap / dv, rel=0.1)
            closing += 1
        elif dv < -0.3:
            assert np.isinf(ttc[vid]), f"{vid} is faster than the CAV"
    assert closing >= 2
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
    cfg = load_config(None, ["radio.n_resource_units=8", "radio.cluster_size=1", "perception.range_long_m=20",
                             "perception.range_short_m=15"])
    vehicles = [FakeVehicle("cav", True, x_m=0.0, speed_mps=10.0, length_m=4.0),
                FakeVehicle("lead", False, x_m=30.0, speed_mps=6.0, length_m=4.0,
                            speed_profile=lambda t: max(6.0 - 2.0 * t, 0.0))]
    sim = CoSimulation(FakeBackend(vehicles, road_m=10_000), RSU, cfg, make_policy("genie", cfg))
    sim.start()
    sim.step()
    lv = sim.prepare_long()
    snap, row = lv.snapshot, lv.cav_rows
    lead = snap.leader_index[row[0]]
    assert lead >= 0 and snap.gap_m[row[0]] > cfg.perception.range_long_m and np.isnan(lv.leader.gap_m[0])
    genie, none = BASELINES["genie"](cfg), BASELINES["none"](cfg)
    u_genie = genie.long_term(lv).u_mps2
    u_none = none.long_term(lv).u_mps2
    expected = cth_acceleration(snap.gap_m[row], snap.speed_mps[row], snap.speed_mps[[lead]], snap.accel_mps2[[lead]],
                                snap.allowed_speed_mps[row], cfg.safety, cfg.control, cfg.traffic.dynamics)
    assert snap.accel_mps2[lead] == pytest.approx(-2.0), "the truth the genie reads includes the braking"
    np.testing.assert_allclose(u_genie, expected, rtol=0, atol=1e-12)
    cruise = cfg.control.cruise_gain * (snap.allowed_speed_mps[row] - snap.speed_mps[row])
    np.testing.assert_allclose(u_none, np.clip(cruise, cfg.traffic.dynamics.accel_min_mps2,
                                               cfg.traffic.dynamics.accel_max_mps2), atol=1e-12)
    assert u_genie[0] < u_none[0], "knowing the slower leader, the genie accelerates less"
    sim.commit_long(none.long_term(lv))
    short = sim.prepare_short(0)
    assert not genie.requests(short).any() and not none.requests(short).any()


def test_voi_requests_unscored_candidates_by_the_fallback_and_scored_ones_only_above_dl_th():
    sim, lv, cfg = views("voi", overrides=["voi.threshold_bits=1e9", "voi.min_samples=4"])
    policy = BASELINES["voi"](cfg)
    sim.commit_long(policy.long_term(lv))
    short = sim.prepare_short(0)
    assert np.isnan(short.candidates.voi_bits).all(), "no samples yet"
    assert requested_ids(short, policy.requests(short)) == [short.snapshot.ids[short.candidates.rows[0, 0]]], \
        "the fallback ranks the unscored candidates: the nearest (no TTC estimate yet)"
    sim, lv, cfg = views("voi", overrides=["voi.threshold_bits=1e9", "voi.min_samples=4"], warm_s=3.0)
    policy = BASELINES["voi"](cfg)
    sim.commit_long(policy.long_term(lv))
    short = sim.prepare_short(0)
    scored = np.isfinite(short.candidates.voi_bits) & (short.candidates.rows >= 0)
    assert scored.any()
    assert not (policy.requests(short) & scored).any(), "nothing scored reaches an absurd DL_th"


def test_unknown_policy_is_a_user_error():
    with pytest.raises(UserError, match="unknown policy 'magic'"):
        make_policy("magic", load_config())
    assert {"none", "nearest", "voi", "all", "random", "aoi", "ttc", "genie"} <= set(policy_names())
