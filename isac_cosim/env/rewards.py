"""Rewards of the RL environment (MODEL 14.3, 14.5): training signals, the one place besides ``safety.py`` where the
truth is read, and never an input of a decision.

CAV (long-term transition τ → τ + 1, MODEL 14.1): computed on the snapshot at τ + 1, after SUMO has executed the
action of τ, and including the collisions of that step, so that it depends on the action it is credited to.

* ``safety`` (default): r = −w_risk·risk − w_collision·collision − w_rear·rear − w_efficiency·efficiency with
  risk = (1 − Ξ/Ξ_th)₊ (Ξ the TTC to the predecessor, Ξ_th its risk threshold, MODEL 7.5), collision = 1 if the CAV
  took part in a collision in the step, rear = (1 − Ξ_rear/Ξ_th,rear)₊ (the follower's TTC to the CAV, the follower's
  threshold) and efficiency = (1 − ϑ/ϑ_ref)₊ (ϑ_ref the lane's speed limit). Zero in free, safe flow.
* ``paper``: w_ttc·min(Ξ, cap)/cap − w_risk·1[Ξ < Ξ_th] − w_spacing·|e|/d − w_velocity·|ẽ|/10 − collision_penalty
  ·collision (eq. U-v; w_ttc without a predecessor).

Each term is returned on its own (:class:`CavRewardTerms`), so the trainer logs them separately.

RSU (short-term slot): −w_crb·mean over its sensed pairs of [log₁₀(1 + CRB_θ/σ_θ,floor²) + log₁₀(1 + CRB_d/σ_d,floor²)]
− w_rate·(deliveries to CAVs in its clusters that failed the rate constraint in the slot); these depend on the
slot's beams.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from isac_cosim import safety
from isac_cosim.config import Config, RewardConfig
from isac_cosim.traffic.snapshot import TrafficSnapshot

TERMS = ("risk", "collision", "rear", "efficiency")
"""Names of the CAV reward terms (``safety`` kind), in the column order of :attr:`CavRewardTerms.matrix`."""


@dataclass(frozen=True)
class CavRewardTerms:
    """The unweighted terms (n,) of n CAVs' rewards and their weighted total (n,)."""

    risk: np.ndarray
    collision: np.ndarray
    rear: np.ndarray
    efficiency: np.ndarray
    total: np.ndarray

    @property
    def matrix(self) -> np.ndarray:
        """(n, 4) the weighted terms (each ≤ 0 for ``safety``), columns as :data:`TERMS`."""
        return np.stack([self.risk, self.collision, self.rear, self.efficiency], axis=1)


def graded_risk(ttc_s: np.ndarray, threshold_s: np.ndarray) -> np.ndarray:
    """(1 − Ξ/Ξ_th)₊ ∈ [0, 1]: 0 at or above the threshold (and when not closing, Ξ = ∞), 1 at contact."""
    with np.errstate(invalid="ignore", divide="ignore"):
        r = 1.0 - np.asarray(ttc_s, float) / np.asarray(threshold_s, float)
    return np.clip(np.nan_to_num(r, nan=0.0, neginf=0.0), 0.0, 1.0)


def cav_rewards(snap: TrafficSnapshot, rows: np.ndarray, collided: np.ndarray, config: Config) -> CavRewardTerms:
    """Rewards of the CAVs at snapshot ``rows`` (n,) of the state τ + 1; ``collided`` (n,) bool: in a collision
    during the step τ → τ + 1. Terms are weighted (``total`` is their sum)."""
    w: RewardConfig = config.agents.reward
    cfg = config.safety
    rows = np.asarray(rows, np.int64)
    v = snap.speed_mps[rows]
    lead = snap.leader_index[rows]
    has = lead >= 0
    gap = np.where(has, snap.gap_m[rows], np.inf)
    v_l = np.where(has, snap.speed_mps[np.maximum(lead, 0)], v)
    ttc = np.where(has, safety.time_to_collision_s(np.maximum(gap, 0.0), v, v_l), np.inf)
    threshold = safety.risk_threshold_s(v, cfg)
    hit = np.asarray(collided, float)
    if w.kind == "paper":
        bounded = np.minimum(ttc, w.ttc_cap_s) / w.ttc_cap_s
        risky = (ttc < threshold).astype(float)
        d_des = safety.desired_gap_m(v, cfg)
        e = np.where(has, np.abs(safety.spacing_error_m(np.where(has, gap, 0.0), v, cfg)) / d_des, 0.0)
        ev = np.where(has, np.abs(v - v_l) / 10.0, 0.0)
        risk = -w.w_risk * risky
        rear = -(w.w_spacing * e + w.w_velocity * ev)
        col = -w.collision_penalty * hit
        eff = w.w_ttc * np.where(has, bounded, 1.0)
        return CavRewardTerms(risk, col, rear, eff, risk + col + rear + eff)
    risk = -w.w_risk * graded_risk(ttc, threshold)
    fol = snap.follower_index[rows]
    behind = fol >= 0
    v_f = np.where(behind, snap.speed_mps[np.maximum(fol, 0)], 0.0)
    gap_f = np.where(behind, snap.follower_gap_m[rows], np.inf)
    ttc_rear = np.where(behind, safety.time_to_collision_s(np.maximum(gap_f, 0.0), v_f, v), np.inf)
    rear = -w.w_rear * graded_risk(ttc_rear, safety.risk_threshold_s(v_f, cfg))
    v_ref = snap.allowed_speed_mps[rows]
    with np.errstate(invalid="ignore", divide="ignore"):
        slow = np.where(np.isfinite(v_ref) & (v_ref > 0), 1.0 - v / v_ref, 0.0)
    eff = -w.w_efficiency * np.clip(slow, 0.0, 1.0)
    col = -w.w_collision * hit
    return CavRewardTerms(risk, col, rear, eff, risk + col + rear + eff)


def transition_rewards(snap: TrafficSnapshot, cav_ids: Sequence[str], config: Config
                       ) -> tuple[np.ndarray, np.ndarray, CavRewardTerms]:
    """The rewards of the long-term transitions τ → τ + 1 of the CAVs ``cav_ids`` (n,) that acted in τ, on the snapshot
    at τ + 1 (MODEL 14.1). Returns ``here`` (n,): the CAV is still in the network (a CAV that left forms no
    transition), ``hit`` (n_here,): it was in a collision in the step (the transition terminates), and the reward
    terms of the CAVs here."""
    ids = list(cav_ids)
    rows = snap.index_of(ids) if ids else np.zeros(0, np.int64)
    here = rows >= 0
    collided_ids = {v for c in snap.events.collisions for v in c[:2]}
    hit = np.array([v in collided_ids for v in np.asarray(ids, dtype=object)[here].tolist()], bool)
    return here, hit, cav_rewards(snap, rows[here], hit, config)


def rsu_rewards(outcome, failed_cav_rows: np.ndarray, clusters: np.ndarray, n_rsu: int,
                config: Config) -> np.ndarray:
    """(R,) RSU rewards of one short-term slot from its radio ``outcome`` (``RadioOutcome``), the CAV rows whose
    delivery failed and the serving clusters (V, C) of the long-term slot."""
    w = config.agents.reward
    rc = config.radio
    out = np.zeros(n_rsu)
    if outcome.pair_rsu.size:
        th_floor = math.radians(rc.floor_angle_deg) ** 2
        cost = (np.log10(1.0 + outcome.crb_theta_rad2 / max(th_floor, 1e-30))
                + np.log10(1.0 + outcome.crb_d_m2 / max(rc.floor_range_m**2, 1e-30)))
        total = np.bincount(outcome.pair_rsu, weights=np.minimum(cost, 1e3), minlength=n_rsu)
        count = np.bincount(outcome.pair_rsu, minlength=n_rsu)
        out -= w.w_crb * total / np.maximum(count, 1)
    if failed_cav_rows.size:
        cl = clusters[failed_cav_rows]
        out -= w.w_rate * np.bincount(cl[cl >= 0].ravel(), minlength=n_rsu)
    return out


__all__ = ["CavRewardTerms", "TERMS", "cav_rewards", "graded_risk", "rsu_rewards", "transition_rewards"]
