"""Dedicated sensing beams on top of the stream beams: the ``liu_lite`` benchmark (MODEL 12; RIS-free).

On (RSU r, RU k) an overlay adds an angle-MRT sensing beam w_s = ā(û)/√M of power p_s = share·P_r/K, steered at
a target t; r's stream beam on k (if any) keeps p_c = (1 − share)·(its power), so Σ_k ‖f_rk‖² ≤ P_r still holds.
The two signals carry independent symbols, x = √p_c w_c ζ_c + √p_s w_s s, so every effect adds in power:

* interference: every victim v active on RU k receives |h_rvᴴ w_s|²·p_s = |α_rv|² p_s g(u_rv; w_s) on top of
  MODEL 5's interference, in the coherent mode too (the sensing symbols are not combined with anyone's data);
  the comm user of (r, k) itself is a victim (the p_s |α_c|² g_cs term of MODEL 12);
* illumination: the echo of every vehicle r senses on RU k is lit by everything r transmits on k, so the
  per-RU beam gain entering SNR_tot (MODEL 6) is p_c g(u_rv; w_c) + p_s g(u_rv; w_s). For the target this is
  MODEL 12's p_c g_tc + p_s g_ts; it makes (r, t) a sensed pair on RU k (merged with (r, t)'s own RUs, if any:
  the RU counts, G and gain sums add), and it also lights the comm user by the sensing beam's side lobe.

:func:`liu_power_split` is MODEL 12's closed-form split of one RU's power between the two beams.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from isac_cosim.config import RadioConfig
from isac_cosim.radio.allocation import StreamTable
from isac_cosim.radio.array import dirichlet_gain
from isac_cosim.radio.beams import Beams, beam_gain_toward
from isac_cosim.radio.geometry import PairGeometry


@dataclass(frozen=True)
class SensingOverlay:
    """Sensing beams of one short-term slot, one row per (RSU, RU) that carries one (MODEL 12 liu_lite).

    rsu:     (L,) int64, the RSU r that transmits the sensing beam
    ru:      (L,) int64, the RU k it is transmitted on
    target:  (L,) int64, the sensed vehicle t: a row of this slot's SlotGeometry (it needs no RUs of its own)
    share:   (L,) float64 in [0, 1], p_s/(P_r/K); r's stream beam on k keeps (1 − share) of its power
    steer_u: (L,) float64 in [−1, 1], the direction cosine û the sensing beam is steered at (predicted u_rt)

    At most one overlay per (RSU, RU). Arrays are converted to int64 / float64.
    """

    rsu: np.ndarray
    ru: np.ndarray
    target: np.ndarray
    share: np.ndarray
    steer_u: np.ndarray

    def __post_init__(self) -> None:
        rsu = np.asarray(self.rsu, dtype=np.int64)
        ints = {"rsu": rsu, "ru": np.asarray(self.ru, dtype=np.int64),
                "target": np.asarray(self.target, dtype=np.int64)}
        floats = {"share": np.asarray(self.share, dtype=np.float64),
                  "steer_u": np.asarray(self.steer_u, dtype=np.float64)}
        for name, arr in {**ints, **floats}.items():
            if arr.ndim != 1 or arr.shape != rsu.shape:
                raise ValueError(f"SensingOverlay.{name}: expected shape ({rsu.size},) like rsu, got {arr.shape}")
            object.__setattr__(self, name, arr)
        for name, lo in (("share", 0.0), ("steer_u", -1.0)):
            arr = floats[name]
            bad = ~(np.isfinite(arr) & (arr >= lo) & (arr <= 1.0))
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise ValueError(f"SensingOverlay.{name}[{i}] = {float(arr[i])!r}: expected a value in [{lo:g}, 1]")
        ru = ints["ru"]
        if rsu.size:
            cell = np.stack([ru, rsu], axis=1)
            uniq, counts = np.unique(cell, axis=0, return_counts=True)
            if counts.max() > 1:
                k, r = uniq[counts > 1][0]
                raise ValueError(f"SensingOverlay: RSU {r} has more than one sensing beam on RU {k} "
                                 "(one overlay per RSU and RU)")

    @property
    def size(self) -> int:
        """L, the number of sensing beams (RSU, RU, target) the overlay adds."""
        return int(self.rsu.size)

    def check(self, n_rsus: int, n_ru: int, n_vehicles: int) -> None:
        """Raise ValueError naming the first overlay whose RSU, RU or target index is out of range."""
        for name, n in (("rsu", n_rsus), ("ru", n_ru), ("target", n_vehicles)):
            arr = getattr(self, name)
            bad = (arr < 0) | (arr >= n)
            if bad.any():
                i = int(np.flatnonzero(bad)[0])
                raise ValueError(f"SensingOverlay.{name}[{i}] = {arr[i]}: outside 0..{n - 1}")


class OverlayEffect(NamedTuple):
    """What the overlays of a slot change, indexed like :class:`StreamTable` (MODEL 12).

    comm_scale:     (K·R,) float64, the power factor of the stream beam on cell k·R + r: 1 − share where an
                    overlay is, 1 elsewhere
    interference_w: (A,) float64, Σ over the overlays on the entry's RU of |h_rvᴴ w_s|²·p_s [W]
    stream_gain:    (S,) float64, p_s·g(u_rv; w_s) [W], the sensing beam's gain toward each stream's own
                    vehicle (0 where the stream's cell has no overlay)
    target_rsu, target_veh, target_ru: (L',) int64, the overlays whose target is not served on their cell
    target_gain:    (L',) float64, p_c g(u_rt; w_c) + p_s g(u_rt; w_s) [W] of those targets
    """

    comm_scale: np.ndarray
    interference_w: np.ndarray
    stream_gain: np.ndarray
    target_rsu: np.ndarray
    target_veh: np.ndarray
    target_ru: np.ndarray
    target_gain: np.ndarray


def overlay_effect(overlay: SensingOverlay, beams: Beams, table: StreamTable, pg: PairGeometry,
                   config: RadioConfig, partner: np.ndarray | None = None) -> OverlayEffect:
    """The closed-form effects of ``overlay`` on a slot (MODEL 12); O(A·R) over the RUs that carry overlays.

    partner (V,) int64 or None: each NOMA-paired vehicle's partner (−1 if unpaired), so that a target served on
    its cell as a pair's near user is merged with its stream too.
    """
    n_ru, n_rsu = table.server.shape
    n_veh = pg.d_m.shape[1]
    m = config.n_antennas
    p_s = overlay.share * (config.rsu_power_w / n_ru)
    cell = overlay.ru * n_rsu + overlay.rsu
    which = np.full(n_ru * n_rsu, -1, dtype=np.int64)
    which[cell] = np.arange(overlay.size)
    comm_scale = np.ones(n_ru * n_rsu)
    comm_scale[cell] = 1.0 - overlay.share

    lit = which.reshape(n_ru, n_rsu).take(table.ru, axis=0)
    a_idx, r_idx = np.nonzero(lit >= 0)
    l_idx = lit[a_idx, r_idx]
    pair = r_idx * n_veh + table.veh.take(a_idx)
    d = pg.d_m.take(pair)
    path2 = (config.wavelength_m / (4.0 * np.pi)) ** 2 / (d * d)
    seen = path2 * p_s.take(l_idx) * dirichlet_gain(pg.u.take(pair) - overlay.steer_u.take(l_idx), m)
    interference = np.bincount(a_idx, weights=seen, minlength=table.ru.size)

    s_l = which.take(table.ru.take(table.stream_entry) * n_rsu + table.stream_rsu)
    s_idx = np.flatnonzero(s_l >= 0)
    s_l = s_l[s_idx]
    s_pair = table.stream_rsu.take(s_idx) * n_veh + table.veh.take(table.stream_entry.take(s_idx))
    stream_gain = np.zeros(table.stream_entry.size)
    stream_gain[s_idx] = p_s.take(s_l) * dirichlet_gain(pg.u.take(s_pair) - overlay.steer_u.take(s_l), m)

    served = table.server[overlay.ru, overlay.rsu]
    merged = (served >= 0) & (overlay.target == served)
    if partner is not None:
        merged |= (served >= 0) & (overlay.target == partner.take(np.maximum(served, 0)))
    keep = np.flatnonzero(~merged)
    r, k, t = overlay.rsu[keep], overlay.ru[keep], overlay.target[keep]
    u_rt = pg.u[r, t]
    comm = beam_gain_toward(beams, table, pg, config, r, k, u_rt) * (1.0 - overlay.share[keep])
    gain = comm + p_s[keep] * dirichlet_gain(u_rt - overlay.steer_u[keep], m)
    return OverlayEffect(comm_scale, interference, stream_gain, r, t, k, gain)


def check_overlay_power(beams: Beams, table: StreamTable, overlay: SensingOverlay, config: RadioConfig) -> None:
    """Raise ValueError if an RSU's raw beams plus sensing beams radiate more than P_r (MODEL 4, 12).

    Σ_k (1 − share_rk)‖f_rk‖² + share_rk·P_r/K over the RUs r serves or senses on; MRT and ZF beams meet it by
    construction (their per-RU power is at most P_r/K).
    """
    if beams.kind != "raw":
        return
    n_ru, n_rsu = table.server.shape
    if beams.raw_weights.shape != (n_rsu, n_ru, config.n_antennas):
        raise ValueError(f"raw beams: expected weights of shape {(n_rsu, n_ru, config.n_antennas)}, "
                         f"got {beams.raw_weights.shape}")
    scale = np.ones((n_ru, n_rsu))
    scale[overlay.ru, overlay.rsu] = 1.0 - overlay.share
    used = np.sum(np.abs(beams.raw_weights) ** 2, axis=2) * (table.server.T >= 0) * scale.T
    total = used.sum(axis=1) + np.bincount(overlay.rsu, weights=overlay.share, minlength=n_rsu) * (
        config.rsu_power_w / n_ru)
    if np.any(total > config.rsu_power_w * (1.0 + 1e-9)):
        r = int(np.argmax(total))
        raise ValueError(f"raw beams: RSU {r} radiates {total[r]:.4g} W with its sensing beams > P_r = "
                         f"{config.rsu_power_w:.4g} W (Σ_k ‖f_rk‖² ≤ P_r, MODEL 4, 12)")


def liu_power_split(p_total_w: np.ndarray | float, gamma_min: np.ndarray, interference_plus_noise_w: np.ndarray,
                    alpha_c2: np.ndarray, g_cc: np.ndarray, g_cs: np.ndarray, g_tc: np.ndarray | None = None,
                    g_ts: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """MODEL 12 liu_lite: (p_c, p_s) of one RU's power P between the comm beam w_c and the sensing beam w_s.

    With g_xy = |ā(u_x)ᴴ w_y|² (unit-norm beams) the user's SINR_c = p_c|α_c|²g_cc / (p_s|α_c|²g_cs + I + σ²) ≥ Γ
    holds for every p_s ≤ p_s* and the illumination p_c g_tc + p_s g_ts = P g_tc + p_s (g_ts − g_tc) grows with
    p_s when g_ts ≥ g_tc (the sensing beam points at the target), so the optimum is

        p_s* = (P − Γ(I + σ²)/(|α_c|² g_cc)) / (1 + Γ g_cs/g_cc),   clipped to [0, P],   p_c = P − p_s,

    with p_c evaluated as (P Γ g_cs/g_cc + Γ(I + σ²)/(|α_c|² g_cc)) / (1 + Γ g_cs/g_cc), free of cancellation
    when p_s ≈ P (so SINR_c = Γ holds to rounding),

    comm only (p_s = 0) when p_s* < 0: even the whole RU cannot meet Γ (or g_cc = 0). If g_tc and g_ts are given,
    the split is also comm only where g_ts < g_tc (the comm beam lights the target better). All arrays
    broadcast; [W] for powers, linear for Γ and gains. Returns float64 arrays of the broadcast shape.
    """
    p = np.asarray(p_total_w, dtype=np.float64)
    gamma = np.asarray(gamma_min, dtype=np.float64)
    link = np.asarray(alpha_c2, dtype=np.float64) * np.asarray(g_cc, dtype=np.float64)
    g_cc = np.asarray(g_cc, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        need = np.where(gamma > 0, gamma * np.asarray(interference_plus_noise_w, dtype=np.float64) / link, 0.0)
        leak = np.where(gamma > 0, gamma * np.asarray(g_cs, dtype=np.float64) / g_cc, 0.0)
        p_s = (p - need) / (1.0 + leak)
        p_c = (p * leak + need) / (1.0 + leak)
    split = np.isfinite(p_s) & (p_s > 0)
    if g_tc is not None and g_ts is not None:
        split &= np.asarray(g_ts) >= np.asarray(g_tc)
    p_c, p_s, p = np.broadcast_arrays(np.where(split, p_c, p), np.where(split, np.minimum(p_s, p), 0.0), p)
    return p_c.copy(), p_s.copy()


def liu_share(gamma_min: np.ndarray, sinr_alone: np.ndarray, g_cc: np.ndarray, g_cs: np.ndarray) -> np.ndarray:
    """The overlay ``share`` p_s*/P of :func:`liu_power_split` from the comm user's SINR without the overlay.

    sinr_alone = P|α_c|²g_cc/(I + σ²), the user's SINR on the RU at full power and no sensing beam (one evaluation
    of the slot without overlays gives it, single-RSU service), so Γ(I + σ²)/(|α_c|²g_cc) = Γ·P/sinr_alone and
    share = (1 − Γ/sinr_alone)/(1 + Γ g_cs/g_cc), clipped to [0, 1] (0 where Γ cannot be met). Arrays broadcast.
    """
    gamma = np.asarray(gamma_min, dtype=np.float64)
    alone = np.asarray(sinr_alone, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        leak = np.asarray(g_cs, dtype=np.float64) / np.asarray(g_cc, dtype=np.float64)
    _, p_s = liu_power_split(1.0, gamma, np.ones_like(alone), alone, np.ones_like(alone), leak)
    return p_s
