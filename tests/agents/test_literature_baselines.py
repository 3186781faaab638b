"""liu_lite and dou_lite (MODEL 12) inside the co-simulation: their defining properties."""

from __future__ import annotations

import numpy as np

from agents.baselines import BASELINES, one_ru_echo_snr
from isac_cosim.config import load_config
from isac_cosim.radio.mi_schedule import rus_needed_for_mi
from isac_cosim.radio.procedures import sinr_targets
from isac_cosim.sim.loop import CoSimulation
from isac_cosim.traffic.fake import FakeBackend, FakeVehicle
from isac_cosim.traffic.rsus import RsuSite

RSU = [RsuSite("rsu_0", np.array([80.0, 12.0, 15.0]), np.array([1.0, 0.0, 0.0]), "test")]


def run_slot(policy_name, vehicles, overrides=()):
    cfg = load_config(None, ["radio.n_resource_units=8", "radio.cluster_size=1", *overrides])
    policy = BASELINES[policy_name](cfg)
    sim = CoSimulation(FakeBackend(vehicles, road_m=10_000), RSU, cfg, policy)
    sim.start()
    lv = sim.prepare_long()
    sim.commit_long(policy.long_term(lv))
    short = sim.prepare_short(0)
    req = policy.requests(short)
    plan = policy.radio_plan(short, req)
    sim.commit_short(req, plan)
    rec = sim.last_short
    return sim, short, req, plan, (rec.outcome, rec.veh_rows, rec.allocation)


def test_liu_lite_holds_the_users_sinr_at_its_target_when_the_constraint_binds():
    """Single-RSU service: the closed-form split is exact, so every RU of the CAV ends at SINR = Γ."""
    vehicles = [FakeVehicle("cav", True, x_m=60.0, speed_mps=10.0, length_m=4.0),
                FakeVehicle("hdv", False, x_m=90.0, lane=1, speed_mps=10.0, speed_profile=lambda t: 10.0)]
    sim, short, req, plan, last = run_slot("liu_lite", vehicles)
    outcome, active, alloc = last[:3]
    assert plan.mode == "liu" and req.any(), "the CAV asks for its candidate's report"
    cav = int(np.flatnonzero(short.snapshot.ids[active] == "cav")[0])
    rus = np.flatnonzero(alloc.rho[cav])
    assert rus.size >= 1
    gamma = sinr_targets(plan.items[active][[cav]], np.array([rus.size]), short.short_slot_s, sim.config.radio)[0]
    assert 0 < gamma < np.min(outcome.sinr[cav, rus]) * 10
    np.testing.assert_allclose(outcome.sinr[cav, rus], gamma, rtol=1e-9)
    hdv = int(np.flatnonzero(short.snapshot.ids[active] == "hdv")[0])
    assert not alloc.rho[hdv].any() and hdv in outcome.pair_veh, "sensed by overlays, without RUs of its own"
    assert outcome.n_ru[outcome.pair_veh == hdv].max() == sim.config.radio.n_resource_units


def test_dou_lite_schedules_the_most_targets_that_fit_and_pairs_cavs_in_one_beam():
    hdv_x = (30.0, 70.0, 110.0, 150.0, 190.0)
    vehicles = [FakeVehicle("c0", True, x_m=168.0, speed_mps=10.0, length_m=4.0),
                FakeVehicle("c1", True, x_m=180.0, lane=1, speed_mps=10.0, length_m=4.0)]
    vehicles += [FakeVehicle(f"h{i}", False, x_m=x, lane=0 if i % 2 else 1, speed_mps=10.0,
                             speed_profile=lambda t: 10.0) for i, x in enumerate(hdv_x)]
    sim, short, req, plan, last = run_slot("dou_lite", vehicles, ["perception.share_range_m=200"])
    cfg = sim.config.radio
    c = short.candidates
    targets = np.unique(c.rows[c.rows >= 0])
    cost = rus_needed_for_mi(one_ru_echo_snr(short, targets), BASELINES["dou_lite"].I_REQ_BITS,
                             cfg.n_resource_units, cfg.tones_per_ru * cfg.n_symbols)
    budget = cfg.n_resource_units - 2
    chosen = set(c.rows[req].tolist())
    ok = np.sort(cost[cost >= 0])
    best_count = int(np.searchsorted(np.cumsum(ok), budget, side="right"))
    assert len(chosen) == best_count, "the cheapest-first schedule attains the maximum count"
    assert sum(cost[np.isin(targets, list(chosen))]) <= budget
    outcome, active, alloc = last[:3]
    assert plan.mode == "dou"
    cavs = np.flatnonzero(np.isin(short.snapshot.ids[active], ["c0", "c1"]))
    shared = alloc.rho[cavs[0]] & alloc.rho[cavs[1]]
    assert shared.any(), "two CAVs ~90 m down the array axis fall in one beam and share RUs as a NOMA pair"
    assert (outcome.rate_bps[cavs] > 0).all()
