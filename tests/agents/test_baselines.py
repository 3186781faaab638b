"""Each MODEL 12 baseline's defining behaviour, on real views of a scripted co-simulation (fake backend)."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from agents.baselines import BASELINES
from agents.policy import make_policy, policy_names
from isac_cosim.config import load_config
from isac_cosim.control.controller import cth_acceleration
from isac_cosim.control.planning import budgeted, stream_capacity
from isac_cosim.errors import UserError
from isac_cosim.sim.loop import CoSimulation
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


ORDERINGS = ["random", "aoi", "nearest", "ttc", "voi", "voi_decision", "all"]


def short_views(name, overrides=(), warm_s=1.0):
    """The scripted scene after ``warm_s`` of ``all`` (the network tracks every HDV), the policy's long-term decision
    taken, and a function giving short-term slot t's view with hand-made ages of the CAV's information (n_cav, C)."""
    sim, lv, cfg = views(name, overrides=["voi.threshold_bits=0", *overrides], warm_s=warm_s)
    policy = BASELINES[name](cfg)
    policy.reset(3)
    sim.commit_long(policy.long_term(lv))

    def at(t, age_s=None):
        short = sim.prepare_short(t)
        if age_s is None:
            return short
        return replace(short, age_fn=lambda: np.asarray(age_s, float))

    return policy, at


def test_a_static_ranking_yields_a_refreshed_top_candidate_to_the_next():
    """Hand-made ShortTermView in slot t = 3: the nearest candidate was refreshed in slot 1 (age 2δ ≤ 3δ), so
    ``nearest`` asks for the second nearest (the refresh rule masks before the pick, MODEL 8), with its ranking
    cached from slot 0."""
    policy, at = short_views("nearest")
    s0 = at(0)
    c = s0.candidates
    first = requested_ids(s0, policy.requests(s0))
    assert first == [s0.snapshot.ids[c.rows[0, 0]]]
    age = np.full(c.rows.shape, np.inf)
    age[0, 0] = 2 * s0.short_slot_s
    s3 = at(3, age)
    assert requested_ids(s3, policy.requests(s3)) == [s3.snapshot.ids[c.rows[0, 1]]]
    age[0, 0] = 4 * s0.short_slot_s
    s3 = at(3, age)
    assert requested_ids(s3, policy.requests(s3)) == first, "refreshed before this long-term slot: asked again"


@pytest.mark.parametrize("name", ORDERINGS)
def test_every_ordering_masks_the_refreshed_candidates_before_it_picks(name):
    """Slot t = 2 with what the policy asked for in slot 0 refreshed (in slot 1): it asks for others instead of
    nothing (four candidates, at most one of them refreshed for the single-item orderings)."""
    policy, at = short_views(name)
    s0 = at(0)
    picked = policy.requests(s0)
    assert picked.any()
    if name == "all":
        picked = picked & (np.arange(picked.shape[1]) == np.argmax(picked, axis=1)[:, None])
    age = np.where(picked, 1 * s0.short_slot_s, np.inf)
    s2 = at(2, age)
    again = policy.requests(s2)
    assert again.any(), f"{name}: the next candidate must take the refreshed one's place"
    assert not (again & picked).any(), f"{name}: a candidate refreshed in this long-term slot is asked for again"


@pytest.mark.parametrize("name", ORDERINGS)
@pytest.mark.parametrize("budget", [1, 2, 3])
def test_the_request_budget_caps_every_ordering(name, budget):
    """``control.request_budget`` = b: at most b requests per CAV and slot, for every ordering; the orderings that
    rank every candidate (nearest, aoi, random, all; voi_decision with DL_th = 0) use all b of them."""
    policy, at = short_views(name, overrides=[f"control.request_budget={budget}", "radio.n_resource_units=32"])
    for t in range(3):
        short = at(t)
        n = policy.requests(short).sum(axis=1)
        assert (n <= budget).all()
        if name in ("nearest", "aoi", "random", "all", "voi_decision") and t == 0:
            assert (n == budget).all(), f"{name}: {n} requests, budget {budget}"


def test_fill_fills_the_slots_ru_streams_and_never_exceeds_them():
    """``voi.selection: fill`` with ``auto``: descending VoI across the CAVs until the RU-streams are spent: with 16
    streams, 5 for the first HDV (and the CAV) and 4 for each further one, 3 HDVs (13 streams; a fourth needs 17)."""
    policy, at = short_views("voi_decision", overrides=["radio.n_resource_units=16"])
    short = at(0)
    assert stream_capacity(short) == 16
    req = policy.requests(short)
    assert req.sum() == 3
    cost = 1 + req.sum() * short.config.radio.sense_rus
    assert cost <= stream_capacity(short) < cost + short.config.radio.sense_rus


def test_voi_decision_ranks_by_the_decision_voi_and_dl_th_is_a_floor():
    """The requests of ``voi_decision`` are the candidates of highest decision VoI (MODEL 8.1) among those above DL_th;
    with an absurd DL_th only the fallback (candidates nobody tracks) could be asked for, and here all are tracked."""
    policy, at = short_views("voi_decision", overrides=["control.request_budget=2"])
    short = at(0)
    bits = policy.voi_bits(short)
    assert np.isfinite(bits[short.candidates.rows >= 0]).all(), "after `all`, every candidate is tracked"
    got = np.flatnonzero(policy.requests(short)[0])
    order = np.argsort(-np.where(short.candidates.rows[0] >= 0, bits[0], -np.inf), kind="stable")
    assert set(got) == set(order[:2])
    policy, at = short_views("voi_decision", overrides=["voi.threshold_bits=100"])
    assert not policy.requests(at(0)).any()


def test_voi_decision_runs_without_the_spacing_tracker_and_reports_its_own_voi():
    """``voi_decision`` reads no spacing VoI, so the co-simulation leaves that tracker unsampled
    (``needs_spacing_voi``): every decision and every metric but the VoI distribution is the same as with the tracker
    forced on, and the distribution is the decision VoI it hands back (``Controls.voi_bits``, ≥ DL_th), not the
    spacing VoI."""
    def run(spacing_voi):
        cfg = load_config(None, ["radio.n_resource_units=8", "radio.cluster_size=1", "radio.sense_rus=4",
                                 "voi.min_samples=4", "voi.threshold_bits=0"])
        vehicles = [FakeVehicle("cav", True, x_m=0.0, speed_mps=10.0, length_m=4.0)]
        vehicles += [FakeVehicle(f"h{i}", False, x_m=x, lane=1, speed_mps=v, speed_profile=lambda t, v=v: v)
                     for i, (x, v) in enumerate(zip((40.0, 70.0, 20.0, 90.0), (10.0, 5.0, 12.0, 3.0)))]
        policy = make_policy("voi_decision", cfg)
        sim = CoSimulation(FakeBackend(vehicles, road_m=10_000), RSU, cfg, policy, spacing_voi=spacing_voi)
        seen = []

        class Spy:
            def on_long_slot(self, record):
                seen.append((record.candidates.voi_bits.copy(), record.controls.voi_bits.copy()))

            def on_short_slot(self, record):
                pass

        sim.observers.append(Spy())
        sim.start()
        return sim, sim.run(4.0), seen

    lean, m_lean, seen = run(None)
    full, m_full, _ = run(True)
    assert not lean.spacing_voi and full.spacing_voi
    assert len(lean.selection.voi_short) == 0 < len(full.selection.voi_short)
    voi_keys = {k for k in m_full if k.startswith("voi_selected_")}
    same = [json.dumps({k: v for k, v in m.items() if k not in voi_keys}, sort_keys=True) for m in (m_lean, m_full)]
    assert same[0] == same[1]
    assert m_lean["hdv_estimates_delivered"] > 0
    logged = np.concatenate([np.nan_to_num(b, nan=-1.0).ravel() for b, _ in seen])
    handed = np.concatenate([np.nan_to_num(b, nan=-1.0).ravel() for _, b in seen])
    np.testing.assert_array_equal(logged, handed)
    decision = handed[handed >= 0.0]
    assert m_lean["voi_selected_count"] == decision.size > 0
    assert m_lean["voi_selected_max_bits"] == pytest.approx(float(decision.astype(np.float32).max()))
