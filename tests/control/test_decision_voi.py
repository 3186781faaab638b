"""The decision VoI of MODEL 8.1 on hand-made scenes (MODEL 10): what a report would change in the CAV's next command.

One CAV at the origin, lane 0, heading +x at 12 m/s (free speed 14 m/s); one candidate HDV whose *truth* drives 500 m
away in lane 1, so everything the VoI sees of it is the hand-made network track (and, where given, the CAV's own
track): a value that depended on the truth would show here.
"""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.config import load_config
from isac_cosim.control.decision_voi import decision_voi_bits, decision_voi_bound_bits, fuse_report
from isac_cosim.sim.perception import leader_view, relative_to
from isac_cosim.sim.types import Candidates, KnownVehicles, LongTermView, Observers
from isac_cosim.traffic.fake import FakeBackend, FakeVehicle

CFG = load_config()
LANE_W = 4.0
"""The fake backend's lane width: lane 1 is centred at y = 4 m."""


def track(x, y, vx, vy=0.0, ax=0.0, pos_std=0.1, speed_std=0.1, accel_std=0.1):
    """A state (6,) and a diagonal covariance (6, 6)."""
    state = np.array([x, y, vx, vy, ax, 0.0])
    cov = np.diag(np.array([pos_std, pos_std, speed_std, speed_std, accel_std, accel_std]) ** 2)
    return state, cov


def scene(report, own=None, slots=2):
    """A LongTermView with the candidate in column 0: the network's track ``report`` (state, covariance) or None (no
    fresh track), and the CAV's own track of it ``own`` (state, covariance) or None (never seen)."""
    vehicles = [FakeVehicle("cav", True, x_m=0.0, speed_mps=12.0, length_m=4.5, desired_speed_mps=14.0),
                FakeVehicle("c", False, x_m=500.0, lane=1, speed_mps=30.0, length_m=4.5)]
    snap = FakeBackend(vehicles, road_m=10_000).start()
    cav_rows = np.flatnonzero(snap.is_cav)
    c_row = int(np.flatnonzero(~snap.is_cav)[0])
    vidx = np.arange(snap.n_vehicles)
    obs = Observers.of(snap, cav_rows, np.zeros(1))
    if own is None:
        known = KnownVehicles.empty()
    else:
        known = KnownVehicles(np.zeros(1, np.int64), vidx[[c_row]], own[0][None], own[1][None], np.full(1, 4.5),
                              np.full(1, 1.8), np.ones(1, np.int8), np.zeros(1))
    rel = relative_to(known, obs)
    shape = (1, slots)
    rows = np.full(shape, -1)
    rows[0, 0] = c_row
    tracked = np.zeros(shape, bool)
    track_x = np.full(shape + (6,), np.nan)
    track_p = np.full(shape + (6, 6), np.nan)
    if report is not None:
        tracked[0, 0] = True
        track_x[0, 0], track_p[0, 0] = report
    size = np.full(shape + (2,), np.nan)
    size[tracked] = (4.5, 1.8)
    nan = np.full(shape, np.nan)
    cand = Candidates(rows, np.where(rows >= 0, 10.0, np.inf), rows >= 0, tracked, nan, nan, nan, nan,
                      np.zeros(shape, bool), np.full(shape, np.inf), np.full(shape, np.inf), track_x, track_p, size)
    return LongTermView(snap.time_s, snap, cav_rows, ("cav",), leader_view(known, rel, obs, 1), np.zeros(1), cand,
                        np.full((1, 0), -1), np.zeros((1, 0)), CFG, known, rel, obs, vidx)


def voi(report, own=None):
    return float(decision_voi_bits(scene(report, own), CFG)[0, 0])


CUT_IN = track(20.0, LANE_W, 8.0, vy=-1.5)
"""Lane 1, 20 m ahead (centre), slower, drifting toward the CAV's lane at 1.5 m/s: enters within H_cut."""


def test_a_predicted_cut_in_ahead_is_worth_bits_and_the_same_vehicle_behind_exactly_zero():
    ahead = voi(CUT_IN)
    behind_state = CUT_IN[0].copy()
    behind_state[0] = -20.0
    behind = voi((behind_state, CUT_IN[1]))
    assert ahead > 1.0, "the report turns cruising into following the cut-in"
    assert behind == 0.0, "behind the CAV it cannot enter the controller"
    steady_state = CUT_IN[0].copy()
    steady_state[3] = 0.0
    assert voi((steady_state, CUT_IN[1])) == 0.0, "staying in its lane it is not predicted to cut in"


def test_a_vehicle_never_seen_gets_a_finite_value_at_once_and_nothing_without_a_network_track():
    bits = decision_voi_bits(scene(CUT_IN, own=None), CFG)
    assert np.isfinite(bits).all() and bits[0, 0] > 0.0
    assert bits[0, 1] == 0.0, "an empty slot"
    assert voi(None) == 0.0, "no fresh network track: nothing to report"


def test_a_report_that_v_already_matches_is_worth_little():
    """The CAV follows its in-lane leader (gap 12 m, below the desired 14 m, at its speed: the law binds); the report
    agrees within half a standard deviation and is no better: fused in, it changes the command by a few cm/s²."""
    own = track(18.75, 0.0, 12.0, pos_std=0.3, speed_std=0.2, accel_std=0.3)
    report = track(18.75 + 0.15, 0.1, 12.0 - 0.1, ax=0.15, pos_std=0.3, speed_std=0.2, accel_std=0.3)
    bits = voi(report, own)
    assert 0.0 < bits < 0.1
    far_off = track(14.0, 0.0, 6.0, pos_std=0.1, speed_std=0.1, accel_std=0.1)
    assert voi(far_off, own) > 1.0, "a sharp report that disagrees changes the command (the test can fail)"


def test_a_vehicle_braking_hard_ahead_is_worth_more_than_the_same_vehicle_cruising():
    """Unknown to the CAV (hidden), known to the network, 20 m ahead in the lane at the CAV's speed."""
    cruising = voi(track(20.0, 0.0, 12.0, ax=0.0))
    braking = voi(track(20.0, 0.0, 12.0, ax=-5.0))
    assert braking > cruising + 1.0


def test_every_value_is_within_the_bound_and_an_emergency_approaches_it():
    bound = decision_voi_bound_bits(CFG)
    dyn = CFG.traffic.dynamics
    assert bound == pytest.approx(0.5 * np.log2(1 + 2 * (dyn.accel_max_mps2 - dyn.emergency_accel_mps2) ** 2 / 0.01))
    assert 7.4 < bound < 7.6, "MODEL 8.1: about 7.5 bit with the defaults"
    rng = np.random.default_rng(5)
    values = []
    for _ in range(200):
        state, cov = track(rng.uniform(-20, 60), rng.choice([-LANE_W, 0.0, LANE_W]) + rng.normal(0, 0.5),
                           rng.uniform(6, 18), vy=rng.normal(0, 1),
                           ax=rng.uniform(-8, 3), pos_std=rng.uniform(0.05, 0.5), speed_std=rng.uniform(0.05, 0.5),
                           accel_std=rng.uniform(0.05, 1))
        own = None if rng.random() < 0.5 else track(state[0] + rng.normal(0, 3), state[1] + rng.normal(0, 1),
                                                    state[2] + rng.normal(0, 2), ax=rng.uniform(-3, 3))
        values.append(voi((state, cov), own))
    values = np.array(values)
    assert (values >= 0).all() and (values <= bound).all()
    assert (values > 1.0).mean() > 0.05 and (values == 0).mean() > 0.3, "the scenes span relevant and irrelevant ones"
    stopped_close = voi(track(10.75, 0.0, 0.0))
    assert bound - 0.5 < stopped_close <= bound, "a stopped vehicle 4 m ahead: emergency braking instead of cruising"


def test_fusion_is_the_inverse_covariance_combination():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(3, 6, 6))
    b = rng.normal(size=(3, 6, 6))
    p = a @ a.transpose(0, 2, 1) + 0.1 * np.eye(6)
    s = b @ b.transpose(0, 2, 1) + 0.1 * np.eye(6)
    x, m = rng.normal(size=(3, 6)), rng.normal(size=(3, 6))
    xf, pf = fuse_report(x, p, m, s)
    info = np.linalg.inv(p) + np.linalg.inv(s)
    np.testing.assert_allclose(pf, np.linalg.inv(info), rtol=1e-8, atol=1e-10)
    expected = np.linalg.solve(info, (np.linalg.inv(p) @ x[..., None] + np.linalg.inv(s) @ m[..., None]))[..., 0]
    np.testing.assert_allclose(xf, expected, rtol=1e-8, atol=1e-10)


def test_the_batched_command_change_equals_the_per_pair_brute_force_on_a_crowded_scene():
    """Three CAVs that know ten, eight and eight of ten HDVs (in their lane, beside, behind, drifting across), a
    report of every HDV for each: the batched D of MODEL 8.1 (which drops the known vehicles that cannot enter the law,
    ``controller.may_enter``) equals a per-pair evaluation of the controller on k_v ⊕ ĉ built by hand."""
    from isac_cosim.control.controller import anticipative_terms, signal_inputs
    from isac_cosim.control.decision_voi import command_change
    from isac_cosim.sim.types import SOURCE_ISAC

    rng = np.random.default_rng(6)
    vehicles = [FakeVehicle(f"cav{i}", True, lane=i % 2, x_m=40.0 * i, speed_mps=12.0, desired_speed_mps=14.0)
                for i in range(3)]
    vehicles += [FakeVehicle(f"h{j}", False, lane=j % 3, x_m=-30.0 + 14.0 * j, speed_mps=11.0) for j in range(10)]
    snap = FakeBackend(vehicles, road_m=10_000).start()
    cav_rows = np.flatnonzero(snap.is_cav)
    vidx = np.arange(snap.n_vehicles)
    obs = Observers.of(snap, cav_rows, np.zeros(cav_rows.size))
    hdv_rows = np.flatnonzero(~snap.is_cav)
    cav_k, tgt, xs, ps = [], [], [], []
    for k in range(cav_rows.size):
        for r in (hdv_rows if k == 0 else rng.choice(hdv_rows, size=8, replace=False)):
            x, p = track(snap.pos_m[r, 0] + rng.normal(0, 2), snap.pos_m[r, 1] + rng.normal(0, 0.4),
                         11.0 + rng.normal(0, 2), vy=rng.choice([-1.5, 0.0, 0.0, 0.0, 1.5]), ax=rng.normal(0, 1.5),
                         pos_std=rng.uniform(0.1, 1.0))
            cav_k.append(k), tgt.append(r), xs.append(x), ps.append(p)
    order = np.lexsort((np.array(tgt), np.array(cav_k)))  # the (CAV, target) key order KnownVehicles keeps
    n = len(cav_k)
    known = KnownVehicles(np.array(cav_k)[order], vidx[np.array(tgt)[order]], np.array(xs)[order],
                          np.array(ps)[order], np.full(n, 4.5), np.full(n, 1.8), np.ones(n, np.int8), np.zeros(n))
    rel = relative_to(known, obs)
    shape = (cav_rows.size, 1)
    cand = Candidates(np.full(shape, -1), np.full(shape, np.inf), np.zeros(shape, bool), np.zeros(shape, bool),
                      *(np.full(shape, np.nan),) * 4, np.zeros(shape, bool), np.full(shape, np.inf),
                      np.full(shape, np.inf), np.full(shape + (6,), np.nan), np.full(shape + (6, 6), np.nan),
                      np.full(shape + (2,), np.nan))
    view = LongTermView(snap.time_s, snap, cav_rows, tuple(f"cav{i}" for i in range(3)),
                        leader_view(known, rel, obs, cav_rows.size), np.zeros(cav_rows.size), cand,
                        np.full((cav_rows.size, 0), -1), np.zeros((cav_rows.size, 0)), CFG, known, rel, obs, vidx)
    pairs_cav = np.repeat(np.arange(3), hdv_rows.size)  # every HDV, known to the CAV (8) or not (2)
    pairs_tgt = np.tile(hdv_rows, 3)
    reports = [track(snap.pos_m[r, 0] + rng.normal(0, 1), snap.pos_m[r, 1] + rng.normal(0, 1.5),
                     11.0 + rng.normal(0, 3), vy=rng.normal(0, 1.2), ax=rng.uniform(-6, 2)) for r in pairs_tgt]
    rep_x = np.array([x for x, _ in reports])
    rep_p = np.array([p for _, p in reports])
    size = np.tile([4.5, 1.8], (pairs_cav.size, 1))
    got = command_change(view, pairs_cav, vidx[pairs_tgt], rep_x, rep_p, size, CFG)

    free, stop_gap, stop = signal_inputs(view, CFG)
    u0, e0, r0 = anticipative_terms(known, rel, obs, free, stop_gap, stop, CFG)
    span = CFG.traffic.dynamics.accel_max_mps2 - CFG.traffic.dynamics.emergency_accel_mps2
    want = []
    for v, t, x, p in zip(pairs_cav, pairs_tgt, rep_x, rep_p):
        rows = np.flatnonzero(known.cav == v)
        mine = rows[known.target_index[rows] == t]
        others = rows[known.target_index[rows] != t]
        fx, fp = (fuse_report(known.x[mine], known.p[mine], x[None], p[None]) if mine.size
                  else (x[None], p[None]))
        one = Observers(*(getattr(obs, f)[[v]] for f in ("xy_m", "lane_heading_rad", "lateral_offset_m",
                                                          "lane_width_m", "length_m", "speed_mps")))
        aug = KnownVehicles(np.zeros(others.size + 1, np.int64), np.append(known.target_index[others], t),
                            np.concatenate([known.x[others], fx]), np.concatenate([known.p[others], fp]),
                            np.full(others.size + 1, 4.5), np.full(others.size + 1, 1.8),
                            np.append(known.source[others], SOURCE_ISAC | (1 if mine.size else 0)).astype(np.int8),
                            np.zeros(others.size + 1))
        u1, e1, r1 = anticipative_terms(aug, relative_to(aug, one), one, free[[v]], stop_gap[[v]], stop[[v]], CFG)
        d = (u1[0] - u0[v]) ** 2 + span**2 * abs(float(e1[0]) - float(e0[v]))
        entered = r1.relevant[-1] or (mine.size and r0.relevant[mine[0]])
        want.append(d if entered else 0.0)
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert (np.array(want) > 0).sum() >= 3 and (np.array(want) == 0).sum() >= 1, "the scene has both kinds"
