"""The RL environments: PettingZoo conformance and seeding, TorchRL specs, action handling (needs SUMO)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

from isac_cosim.env import parallel_env
from scenario_paths import TINY, URBAN

pytestmark = pytest.mark.sumo

URBAN_SHORT = dict(time__warmup_s=90, time__duration_s=1.5)


def test_parallel_api_on_tiny_with_agents_entering_and_leaving():
    env = parallel_env(TINY, time__duration_s=30)
    rng = np.random.default_rng(0)

    def action(agent: str) -> np.ndarray:
        """Seeded random actions; CAVs accelerate (u ≥ 1 m/s²) and keep their lane, so that some reach the end."""
        a = rng.uniform(-1.0, 1.0, env.action_space(agent).shape).astype(np.float32)
        if agent.startswith("cav_"):
            a[0], a[1] = abs(a[0]), 0.0
        return a

    entered, left = set(), set()
    try:
        obs, _ = env.reset(seed=0)
        start = set(env.agents)
        while env.agents:
            before = set(env.agents)
            obs, rew, term, trunc, info = env.step({a: action(a) for a in env.agents})
            entered |= set(env.agents) - start
            if env.agents:
                gone = before - set(env.agents)
                assert all(trunc[a] and not term[a] for a in gone), "leaving the network is a truncation"
                left |= gone
    finally:
        env.close()
    assert entered and left, "CAVs depart into and arrive out of the episode"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        checked = parallel_env(TINY, time__duration_s=30)
        parallel_api_test(checked, num_cycles=3000)
        checked.close()


def test_parallel_api_and_seed_on_urban():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        checked = parallel_env(URBAN, **URBAN_SHORT)
        parallel_api_test(checked, num_cycles=200)
        checked.close()
    parallel_seed_test(lambda: parallel_env(URBAN, **URBAN_SHORT), num_cycles=150)


def test_parallel_seed_on_tiny():
    parallel_seed_test(lambda: parallel_env(TINY, time__duration_s=5), num_cycles=500)


def test_time_scales_are_explicit_and_actions_are_checked():
    env = parallel_env(TINY, time__duration_s=5, time__warmup_s=4)
    obs, info = env.reset(seed=1)
    cav = next(a for a in env.agents if a.startswith("cav"))
    env.action_space(cav).seed(1)  # one Box per agent group: seeds every CAV's and every RSU's sampling
    env.action_space("rsu_0").seed(2)
    assert info[cav]["phase"] == "long"
    phases = []
    for _ in range(25):
        acts = {a: env.action_space(a).sample() for a in env.agents}
        acts[cav] = np.full(env.action_space(cav).shape, 3.0, np.float32)
        obs, rew, term, trunc, info = env.step(acts)
        phases.append(info["rsu_0"]["phase"])
        assert info["rsu_0"]["clipped"] >= env.action_space(cav).shape[0], "out-of-bounds actions are counted"
    assert phases[:11] == ["short"] * 9 + ["long", "short"], "phase of the next step: long every T = 10 steps"
    names = env.cav_names + env.rsu_names
    with pytest.raises(ValueError, match="expected shape"):
        env.step({cav: np.zeros(3)})
    with pytest.raises(KeyError, match="unknown agent"):
        env.step({"cav_999999": np.zeros(10)})
    assert set(env.possible_agents) == set(names)
    env.close()


def _ttc(gap: float, v: float, v_other: float) -> float:
    return 0.0 if gap <= 0 else (gap / (v - v_other) if v > v_other else np.inf)


def test_rewards_equal_the_documented_formula_on_the_ground_truth_after_the_step():
    """MODEL 14.1/14.3: every CAV reward recomputed from SUMO's truth at τ + 1 (the snapshot after the step that
    executed the action), on the step that closes the long-term slot, and 0 on the others:
    −w_risk(1 − Ξ/Ξ_th)₊ − w_collision·1[collision] − w_rear(1 − Ξ_rear/Ξ_th,rear)₊ − w_efficiency(1 − ϑ/ϑ_ref)₊.
    RSUs pay a non-positive CRB/outage cost every slot (the base ``all`` requests every candidate)."""
    from agents.policy import make_base_policy
    from isac_cosim.config import load_config
    from isac_cosim.env.pettingzoo import IsacParallelEnv

    cfg = load_config(None, ["time.duration_s=10", "time.warmup_s=3", "agents.base_policy=all"])
    env = IsacParallelEnv(TINY, cfg, base_policy=make_base_policy(cfg))
    env.reset(seed=2)
    core = env.core
    cfg = core.config
    w, sc = cfg.agents.reward, cfg.safety

    def thr(v: float) -> float:
        return sc.react_s + v / sc.brake_mps2

    checked, rsu_r, with_leader, zeros = 0, [], 0, 0
    while env.agents:
        view = core.view
        closes = core.t == core.n_short - 1
        _, rew, _, _, _ = env.step({a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents})
        rsu_r += [r for a, r in rew.items() if a.startswith("rsu")]
        if not closes:
            zeros += sum(1 for a, r in rew.items() if a.startswith("cav") and r == 0.0)
            assert all(r == 0.0 for a, r in rew.items() if a.startswith("cav")), "CAV rewards on closing steps only"
            continue
        snap = core.sim.snapshot  # τ + 1
        hit = {v for c in snap.events.collisions for v in c[:2]}
        for vid in view.cav_ids:
            name = f"cav_{core.slot_of[vid]}" if vid in core.slot_of else None
            rows = np.flatnonzero(snap.ids == vid)
            if name not in rew or not rows.size:
                continue
            row = int(rows[0])
            v = snap.speed_mps[row]
            expected = -w.w_collision * (vid in hit)
            lead = snap.leader_index[row]
            if lead >= 0:
                ttc = _ttc(snap.gap_m[row], v, snap.speed_mps[lead])
                expected -= w.w_risk * max(0.0, 1.0 - ttc / thr(v))
                with_leader += 1
            fol = snap.follower_index[row]
            if fol >= 0:
                v_f = snap.speed_mps[fol]
                expected -= w.w_rear * max(0.0, 1.0 - _ttc(snap.follower_gap_m[row], v_f, v) / thr(v_f))
            expected -= w.w_efficiency * max(0.0, 1.0 - v / snap.allowed_speed_mps[row])
            assert rew[name] == pytest.approx(expected, rel=1e-5, abs=1e-5), (name, snap.time_s)
            checked += 1
    env.close()
    assert checked > 50 and with_leader > 10 and zeros > 200, (checked, with_leader, zeros)
    rsu_r = np.array(rsu_r)
    assert rsu_r.max() <= 0.0 and (rsu_r < 0).any(), "RSUs pay for CRBs"


@pytest.mark.parametrize("scenario, overrides", [(TINY, ["time.warmup_s=8", "time.duration_s=5"]),
                                                 (URBAN, ["time.warmup_s=60", "time.duration_s=1"])])
def test_torchrl_env_passes_check_env_specs(scenario, overrides):
    import torch
    from torchrl.envs.utils import check_env_specs

    from isac_cosim.config import load_config
    from isac_cosim.env.torchrl import IsacTorchEnv

    torch.set_num_threads(1)
    env = IsacTorchEnv(scenario, load_config(None, overrides))
    check_env_specs(env)
    td = env.rollout(20, break_when_any_done=False)
    assert td["next", "cav", "reward"].shape[-2:] == (env.core.layout.n_cav, 1)
    assert td["next", "cav", "mask"].any(), "some CAV slots are bound"
    env.close()


def test_heuristic_cav_action_reproduces_the_base_controller():
    """``heuristic_cav_action`` is zero in residual mode; in direct mode, decoding it gives the base controller's
    acceleration and lane-keeping steer wherever they lie inside the action bounds (outside, the bound)."""
    env = parallel_env(TINY, time__duration_s=30, time__warmup_s=10, agents__cav_action="direct")
    env.reset(seed=0)
    core = env.core
    for _ in range(3 * core.n_short):  # a few long-term slots, so that CAVs are bound and have leaders
        env.step({a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents})
    bound = core.agents.slot_of_view >= 0
    assert bound.any()
    action = core.heuristic_cav_action()
    assert np.all(np.abs(action) <= 1.0)
    reference = core.agents.base_controls
    decoded = core.agents.cav_command(core.view, action.astype(np.float64))
    dyn = core.config.traffic.dynamics
    u = np.clip(reference.u_mps2, dyn.accel_min_mps2, dyn.accel_max_mps2)
    alpha = np.clip(reference.alpha_rad, -dyn.steer_max_rad, dyn.steer_max_rad)
    assert np.any((u[bound] > dyn.accel_min_mps2) & (u[bound] < dyn.accel_max_mps2)), "some commands not at a bound"
    np.testing.assert_allclose(decoded.u_mps2[bound], u[bound], atol=1e-5)
    np.testing.assert_allclose(decoded.alpha_rad[bound], alpha[bound], atol=1e-6)
    env.close()
    residual = parallel_env(TINY, time__duration_s=5, time__warmup_s=10)
    residual.reset(seed=0)
    assert not residual.core.heuristic_cav_action().any()
    residual.close()


def test_every_observation_lies_in_its_features_range_on_tiny():
    """On tiny (base ``all``, so that the compact state and the RSUs' served lists fill; random actions, the steering
    residual on), every CAV and RSU observation of every step is finite and inside the ranges of the feature table
    (``env/features.py``), which are the observation spaces' bounds; the clipped features do reach into their
    ranges."""
    from agents.policy import make_base_policy
    from isac_cosim.config import load_config
    from isac_cosim.env.core import EnvCore
    from isac_cosim.env.features import cav_layout, rsu_layout

    cfg = load_config(None, ["time.duration_s=6", "time.warmup_s=8", "agents.base_policy=all",
                             "agents.steer_residual=true"])
    env = EnvCore(TINY, cfg, base_policy=make_base_policy(cfg))
    cav, rsu = cav_layout(cfg.voi.n_slots, cfg.agents.n_candidates), rsu_layout()
    rng = np.random.default_rng(0)
    env.reset(4)
    lay = env.layout
    seen = {"cav": [], "rsu": []}
    while not env.finished:
        for group, obs, features in (("cav", env.cav_obs, cav), ("rsu", env.rsu_obs, rsu)):
            assert np.isfinite(obs).all(), group
            low, high = features.low(), features.high()
            bad = np.flatnonzero(((obs < low) | (obs > high)).any(axis=0))
            assert not bad.size, [features.names()[j] for j in bad]
            seen[group].append(obs.copy())
        env.step(rng.uniform(-1, 1, (lay.n_cav, 2)), rng.uniform(-1, 1, (lay.n_rsu, lay.rsu_act_dim)))
    env.close()
    obs = np.concatenate(seen["cav"])
    names = cav.names()
    for name in ("compact0_along", "cand0_voi", "leader_gap", "last_rate"):
        assert np.any(obs[:, names.index(name)] != 0.0), name
    assert np.any(np.concatenate(seen["rsu"])[:, rsu.names().index("served0_rus")] > 0.0)
