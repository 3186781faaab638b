"""The decision value of information (MODEL 8.1, ``voi.target: decision``): what a report would change in what a CAV
does next.

For CAV v with knowledge k_v (MODEL 7.3) and a candidate c whose network track, predicted to the delivery time τ
(the start of the long-term slot: what a report of its first short-term slot carries), is ĉ = (m_c, Σ_c):

* u⁰, e⁰ = the command and emergency flag of the controller of MODEL 7.4 on k_v;
* u⁺, e⁺ = the same on k_v ⊕ ĉ: ĉ fused into v's track of c by inverse covariance (the Kalman update with H = I and
  R = Σ_c, exactly what a delivered report does, ``perception.Perception.receive_reports``), or added as it is where
  v has no track of c;
* D = (u⁺ − u⁰)² + (z_max − z_emerg)²·|e⁺ − e⁰|   [m²/s⁴],
* VoI_dec = ½ log₂(1 + D/σ_u²)   [bit], σ_u = ``voi.decision_floor_mps2``.

Since u ∈ [z_emerg, z_max], 0 ≤ VoI_dec ≤ ½ log₂(1 + 2(z_max − z_emerg)²/σ_u²) (:func:`decision_voi_bound_bits`). It is
0 exactly where c enters v's controller in neither world (behind v, beyond the k vehicles followed, or not predicted to
cut in within H_cut), and 0 where the network has no fresh track of c (there is nothing to report). Never from the
truth: m_c, Σ_c are the network's (``Candidates.track_x``/``track_p``), k_v is v's (``LongTermView.known``).

Batched over the P (CAV, candidate) pairs with a fresh network track, without per-vehicle loops: each pair becomes a
virtual observer with v's pose and k_v ⊕ ĉ, and one call of the controller evaluates all P of them (cost O(Σ_pairs
|k'_v|): one controller term per (CAV, candidate, known vehicle that can enter v's law), once per long-term slot;
k'_v ⊂ k_v drops the known vehicles that are neither in v's lane ahead nor predicted to cut in, which cannot enter
the law in either world, ``controller.may_enter``).
"""

from __future__ import annotations

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control.controller import Relevance, anticipative_terms, may_enter, signal_inputs
from isac_cosim.growable import PairIndex
from isac_cosim.sim.perception import relative_to, tracking
from isac_cosim.sim.types import SOURCE_ISAC, KnownVehicles, LongTermView, Observers, Relative

_RELATIVE_FIELDS = ("gap_m", "gap_var_m2", "lane_offset_m", "lane_offset_var_m2", "speed_mps", "speed_var_m2ps2",
                    "lateral_speed_mps", "lateral_speed_var_m2ps2", "accel_mps2", "accel_var_m2ps4")


def decision_voi_bound_bits(config: Config) -> float:
    """½ log₂(1 + 2(z_max − z_emerg)²/σ_u²): the largest decision VoI (MODEL 8.1) [bit]."""
    dyn = config.traffic.dynamics
    span = dyn.accel_max_mps2 - dyn.emergency_accel_mps2
    return 0.5 * float(np.log2(1.0 + 2.0 * span**2 / config.voi.decision_floor_mps2**2))


World0 = tuple[np.ndarray, np.ndarray, Relevance]
"""(u⁰ (n_cav,), e⁰ (n_cav,), the relevance of the view's known pairs): the controller on k_v
(``controller.heuristic_terms``), when the caller has computed it already."""


def decision_voi_bits(view: LongTermView, config: Config, world0: World0 | None = None) -> np.ndarray:
    """(n_cav, C) float64 VoI_dec(c → v) [bit] of every candidate of the view (module docstring); 0 where the slot is
    empty or the network has no fresh track of the candidate. ``world0``: the controller's terms on k_v, if known."""
    cand = view.candidates
    bits = np.zeros(cand.rows.shape)
    track_x, track_p = cand.track_x, cand.track_p
    if track_x is None or track_p is None:
        raise ValueError("the candidates carry no network tracks (Candidates.track_x): no decision VoI")
    pc, pk = np.nonzero(cand.tracked & (cand.rows >= 0))
    if pc.size == 0:
        return bits
    size = np.full((pc.size, 2), np.nan) if cand.track_size_m is None else cand.track_size_m[pc, pk]
    change = command_change(view, pc, view.vehicle_index[cand.rows[pc, pk]], track_x[pc, pk], track_p[pc, pk], size,
                            config, world0)
    bits[pc, pk] = 0.5 * np.log2(1.0 + change / config.voi.decision_floor_mps2**2)
    return bits


def fuse_report(x: np.ndarray, p: np.ndarray, report_x: np.ndarray, report_p: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """Inverse-covariance fusion of n tracks (x (n, 6), p (n, 6, 6)) with reports of the same vehicles at the same
    time (report_x (n, 6), report_p (n, 6, 6)): P⁺ = (P⁻¹ + Σ⁻¹)⁻¹, x⁺ = P⁺(P⁻¹x + Σ⁻¹m), computed as the Kalman update
    with H = I, R = Σ (MODEL 7.3)."""
    return tracking.update(x, p, report_x, np.eye(tracking.STATE_DIM), report_p)


def command_change(view: LongTermView, cav: np.ndarray, target_index: np.ndarray, report_x: np.ndarray,
                   report_p: np.ndarray, report_size_m: np.ndarray, config: Config, world0: World0 | None = None
                   ) -> np.ndarray:
    """D (P,) [m²/s⁴] of MODEL 8.1 for P (CAV position ``cav`` (P,), vehicle ``target_index`` (P,)) pairs whose report
    would be (``report_x`` (P, 6), ``report_p`` (P, 6, 6), (length, width) ``report_size_m`` (P, 2)); exactly 0 where
    the vehicle enters the CAV's controller in neither world. ``world0`` as in :func:`decision_voi_bits`."""
    dyn = config.traffic.dynamics
    known, obs = view.known, view.observers
    free, stop_gap, stop = signal_inputs(view, config)
    u0, e0, r0 = (anticipative_terms(known, view.relative, obs, free, stop_gap, stop, config) if world0 is None
                  else world0)

    n_pairs = cav.size
    counts = np.bincount(known.cav, minlength=obs.speed_mps.size)
    starts = np.cumsum(counts) - counts
    keys = PairIndex.key(known.cav, known.target_index)
    want = PairIndex.key(cav, target_index)
    pos = np.minimum(np.searchsorted(keys, want), max(keys.size - 1, 0))
    own = (keys[pos] == want) if keys.size else np.zeros(n_pairs, bool)

    fused_x = np.array(report_x, float)
    fused_p = np.array(report_p, float)
    length = np.array(report_size_m[:, 0], float)
    width = np.array(report_size_m[:, 1], float)
    source = np.full(n_pairs, SOURCE_ISAC, np.int8)
    if own.any():
        o = pos[own]
        fused_x[own], fused_p[own] = fuse_report(known.x[o], known.p[o], fused_x[own], fused_p[own])
        length[own], width[own] = known.length_m[o], known.width_m[o]
        source[own] |= known.source[o]

    rep = counts[cav]
    owner = np.repeat(np.arange(n_pairs), rep)
    src = starts[cav][owner] + np.arange(owner.size) - (np.cumsum(rep) - rep)[owner]
    # v's other known vehicles, without its own track of c (replaced by the fused one) and without the ones that can
    # enter the law in neither world (controller.may_enter: a per-pair property of v's estimate, so the law of the
    # augmented knowledge is the same with or without them; tested against the per-pair brute force)
    keep = ~(own[owner] & (src == pos[owner])) & may_enter(known, view.relative, obs, config.control)[src]
    src, owner = src[keep], owner[keep]

    virtual = Observers(obs.xy_m[cav], obs.lane_heading_rad[cav], obs.lateral_offset_m[cav], obs.lane_width_m[cav],
                        obs.length_m[cav], obs.speed_mps[cav])
    fused = KnownVehicles(np.arange(n_pairs), np.asarray(target_index, np.int64), fused_x, fused_p, length, width,
                          source, np.zeros(n_pairs))
    fused_rel = relative_to(fused, virtual)
    # the controller reads the pairs, sizes and relative states, not the network-frame tracks: those of the augmented
    # knowledge are NaN views, not gathered (Q × 42 floats per slot)
    n_aug = src.size + n_pairs
    aug = KnownVehicles(np.concatenate([owner, fused.cav]),
                        np.concatenate([known.target_index[src], fused.target_index]),
                        np.broadcast_to(np.nan, (n_aug, tracking.STATE_DIM)),
                        np.broadcast_to(np.nan, (n_aug, tracking.STATE_DIM, tracking.STATE_DIM)),
                        np.concatenate([known.length_m[src], length]), np.concatenate([known.width_m[src], width]),
                        np.concatenate([known.source[src], source]), np.concatenate([known.age_s[src], fused.age_s]))
    aug_rel = Relative(*[np.concatenate([getattr(view.relative, f)[src], getattr(fused_rel, f)])
                         for f in _RELATIVE_FIELDS])
    u1, e1, r1 = anticipative_terms(aug, aug_rel, virtual, free[cav], stop_gap[cav], stop[cav], config)

    span = dyn.accel_max_mps2 - dyn.emergency_accel_mps2
    change = (u1 - u0[cav]) ** 2 + span**2 * np.abs(e1.astype(float) - e0[cav].astype(float))
    entered_before = np.zeros(n_pairs, bool)
    entered_before[own] = r0.relevant[pos[own]]
    return np.where(r1.relevant[owner.size:] | entered_before, change, 0.0)

