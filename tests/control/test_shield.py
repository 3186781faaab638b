"""The shielded residual of MODEL 14.2 on hand-made scenes (MODEL 10): the closed-form RSS bound against the
distance it inverts, a cut-in the shield must respect, free road, uncertainty, the emergency override, the
asymmetric authority. (That it reads knowledge, never the truth, is the two-worlds test of
``tests/integration/test_residual_policy.py``.)"""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.config import load_config
from isac_cosim.control.shield import (
    rss_accel_bound,
    rss_max_accel,
    rss_min_distance_m,
    shielded_command,
    steer_residual_bound_rad,
)
from isac_cosim.sim.perception import relative_to
from isac_cosim.sim.types import KnownVehicles, Observers

CFG = load_config()
LANE_W = 3.5
NO_SIGNAL = (np.array([np.inf]), np.array([False]))


def own(speed: float = 12.0) -> Observers:
    return Observers(np.zeros((1, 2)), np.zeros(1), np.zeros(1), np.full(1, LANE_W), np.full(1, 4.5),
                     np.full(1, speed))


def known(*vehicles, gap_var: float = 0.0) -> KnownVehicles:
    """Tracks of one CAV at the origin heading +x: (x of the centre, y, vx, vy)."""
    v = np.array(vehicles, float).reshape(-1, 4)
    n = v.shape[0]
    x = np.zeros((n, 6))
    x[:, :4] = v
    p = np.zeros((n, 6, 6))
    p[:, 0, 0] = gap_var
    return KnownVehicles(np.zeros(n, np.int64), np.arange(n), x, p, np.full(n, 4.5), np.full(n, 1.8),
                         np.ones(n, np.int8), np.zeros(n))


def bound(kv: KnownVehicles, speed: float = 12.0, cfg=CFG) -> float:
    obs = own(speed)
    return float(rss_accel_bound(kv, relative_to(kv, obs), obs, *NO_SIGNAL, cfg)[0])


def test_the_closed_form_inverts_the_rss_distance():
    """d_min(u_safe) equals the gap it was computed for (random cases), and d_min grows with u, so every u below
    u_safe passes and every u above fails."""
    rng = np.random.default_rng(0)
    gap, v, vf = rng.uniform(5, 80, 200), rng.uniform(0, 30, 200), rng.uniform(0, 30, 200)
    u = rss_max_accel(gap, v, vf, 0.4, 3.0, 8.0)
    ok = np.isfinite(u)
    assert ok.mean() > 0.5
    d = rss_min_distance_m(u[ok], v[ok], vf[ok], 0.4, 3.0, 8.0)
    np.testing.assert_allclose(d, gap[ok], rtol=1e-9, atol=1e-9)
    assert (rss_min_distance_m(u[ok] - 0.1, v[ok], vf[ok], 0.4, 3.0, 8.0) < gap[ok]).all()
    assert (rss_min_distance_m(u[ok] + 0.1, v[ok], vf[ok], 0.4, 3.0, 8.0) > gap[ok]).all()
    # where no acceleration passes (a standing obstacle right ahead of a fast CAV): −inf
    assert rss_max_accel(np.array([1.0]), np.array([30.0]), np.array([0.0]), 0.4, 3.0, 8.0)[0] == -np.inf


def test_free_road_leaves_the_full_authority_and_a_close_cut_in_removes_the_positive_part():
    """Nothing known ahead: no constraint. An HDV drifting in from the next lane 8 m ahead at the CAV's speed (a cut-in
    predicted within H_cut, MODEL 7.4): the RSS test fails for any acceleration the controller would command, so a
    positive residual is cut to 0 while a negative one passes unchanged."""
    assert bound(known()) == np.inf
    cut = known((12.5, LANE_W, 12.0, -1.0))
    u_safe = bound(cut)
    assert u_safe < 0.0
    cmd = shielded_command(np.array([u_safe, u_safe]), np.array([0.3, 0.3]), np.zeros(2, bool),
                           np.array([1.0, -0.5]), CFG)
    assert cmd.delta_mps2.tolist() == pytest.approx([0.0, -0.5 * CFG.agents.residual_down_mps2])
    assert cmd.clipped.tolist() == [True, False] and cmd.bound_mps2.tolist() == [0.0, 0.0]
    free = shielded_command(np.array([np.inf]), np.array([0.3]), np.zeros(1, bool), np.array([1.0]), CFG)
    assert free.delta_mps2[0] == pytest.approx(CFG.agents.residual_up_mps2) and not free.clipped[0]


def test_the_bound_is_the_projection_and_uncertainty_tightens_it():
    """A leader far enough ahead that some positive residual passes: the executed Δ is the largest that passes
    (Dalal's 1-D projection), and a less certain gap (σ = 3 m, less 2σ) gives a smaller bound."""
    lead = (27.0, 0.0, 12.0, 0.0)  # a 22.5 m gap at equal speeds: u_safe ≈ 1 m/s²
    exact, vague = bound(known(lead)), bound(known(lead, gap_var=9.0))
    assert 0.0 < exact < 2.0
    u_ctrl = exact - 0.2
    cmd = shielded_command(np.array([exact]), np.array([u_ctrl]), np.zeros(1, bool), np.array([1.0]), CFG)
    assert cmd.delta_mps2[0] == pytest.approx(0.2) and cmd.clipped[0]
    assert vague < exact
    obs = own()
    rel = relative_to(known(lead), obs)
    gap = float(rel.gap_m[0])
    assert rss_min_distance_m(np.array([exact]), np.array([12.0]), np.array([12.0]), CFG.agents.shield_react_s,
                              3.0, 8.0)[0] == pytest.approx(gap)


def test_the_emergency_rule_overrides_and_the_authority_is_asymmetric():
    cmd = shielded_command(np.full(3, np.inf), np.array([-8.0, 1.0, 1.0]), np.array([True, False, False]),
                           np.array([1.0, 1.0, -1.0]), CFG)
    assert cmd.u_mps2[0] == -8.0 and cmd.delta_mps2[0] == 0.0 and cmd.emergency[0] and not cmd.clipped[0]
    assert cmd.delta_mps2[1] == pytest.approx(0.5) and cmd.delta_mps2[2] == pytest.approx(-1.5)
    off = load_config(None, ["agents.shield=false"])
    loose = shielded_command(np.array([-5.0]), np.array([0.0]), np.zeros(1, bool), np.array([1.0]), off)
    assert loose.delta_mps2[0] == pytest.approx(0.5), "without the shield only the authority bounds Δ"


def test_the_steering_residual_holds_at_most_the_configured_offset():
    """Lane keeping closes the lateral loop at ω; a steady α holds q ≈ α·ϑ²/(D·ω²): at the bound, 0.3 m."""
    cfg = CFG
    v = np.array([5.0, 13.9, 30.0])
    alpha = steer_residual_bound_rad(v, cfg)
    w, d = cfg.control.lane_keep_omega_rps, cfg.traffic.dynamics.length_m
    np.testing.assert_allclose(np.minimum(alpha * v**2 / (d * w * w), 0.3), 0.3, rtol=1e-12)
    assert (alpha <= cfg.traffic.dynamics.steer_max_rad).all()
