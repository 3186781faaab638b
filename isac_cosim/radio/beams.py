"""Beamformers under the per-RSU power constraint and their response toward every victim (MODEL 4, 5, 12).

A :class:`Beams` value says how every RSU r forms the beam f_rk of the stream it carries on RU k (MODEL 5: one
stream per RSU and RU, toward vehicle s = srv(r, k)):

* ``angle_mrt``: f_rk = √p_rs · ā(û_rs)/√M, steered at a predicted direction cosine û (no phase);
* ``csi_mrt``:   f_rk = √p_rs · h_rsᵏ/‖h_rsᵏ‖ (phase aligned: coherent joint transmission);
* ``zf``:        local zero-forcing f_rk ∝ P⊥{h_rv′ᵏ} h_rsᵏ, nulls toward the vehicles other RSUs serve on RU k
                 (MODEL 12); phase aligned like CSI-MRT;
* ``raw``:       any f (R, K, M), e.g. from a learned policy, with Σ_k ‖f_rk‖² ≤ P_r.

p_rs = power_scale[r, s] · P_r/K, so Σ_k ‖f_rk‖² ≤ P_r holds by construction (MODEL 3, paper E16 corrected).

:func:`beam_responses` evaluates h_rvᵏᴴ f_rk for every victim (v active on k) and every RSU in closed form:
with α = λ/(4πd)·e^{jφ}, φ = 2πf_k d/c (MODEL 4) and D_M the array factor (:mod:`array`),

    angle-MRT  h_rvᴴ f = |α_rv| e^{−jφ_rv} √(p/M) D_M(u_rv − û_rs)
    CSI-MRT    h_rvᴴ f = |α_rv| e^{j(φ_rs − φ_rv)} √(p/M) D_M(u_rv − u_rs)
    ZF         h_rvᴴ f = |α_rv| e^{j(φ_rs − φ_rv)} √p ā_vᴴP⊥ā_s / ‖P⊥ā_s‖ (P⊥ from the victims' steering vectors),

so the cost is O(A·R) for A active (vehicle, RU) entries; only ZF and raw beams need length-M vectors.
:func:`beam_gain_toward` probes the same beams at any direction (a sensing target that is not a victim).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from isac_cosim.config import RadioConfig
from isac_cosim.radio.allocation import StreamTable
from isac_cosim.radio.array import dirichlet_gain, dirichlet_ratio, steering_vector
from isac_cosim.radio.channel import los_phase_rad, ru_offsets_hz
from isac_cosim.radio.geometry import PairGeometry, check_vehicle_finite

BEAM_KINDS = ("angle_mrt", "csi_mrt", "zf", "raw")
ZF_RCOND = 1e-3
"""Pseudo-inverse cut-off of the ZF null space (relative singular value): victims that the array cannot tell
apart in angle (steering vectors within 1e-3 of the span of the others) are nulled jointly; keeps ZF well posed."""
ZF_MIN_RESIDUAL = 1e-3
"""A ZF beam whose ‖P⊥ā_s‖² falls below this fraction of M (30 dB of array gain lost: s is nearly in the
victims' span) cannot serve s and is switched off."""


@dataclass(frozen=True)
class Beams:
    """How every RSU beams on the RUs it serves (MODEL 4, 12).

    kind:        one of BEAM_KINDS
    steer_u:     (R, V) float64, predicted direction cosines û (angle_mrt only; RSU r steers û[r, s] toward s)
    power_scale: (R, V) float64 in [0, 1] or None (= 1): per-RU power of RSU r toward s as a share of P_r/K
    weights:     (R, K, M) complex, raw beams (raw only); entries of RUs an RSU does not serve are ignored
    coherent:    combine a cluster's signals coherently (MODEL 5); default False for angle_mrt, else True
    """

    kind: str
    steer_u: np.ndarray | None = None
    power_scale: np.ndarray | None = None
    weights: np.ndarray | None = None
    coherent: bool | None = None

    def __post_init__(self) -> None:
        if self.kind not in BEAM_KINDS:
            raise ValueError(f"beam kind {self.kind!r}: expected one of {', '.join(BEAM_KINDS)}")
        if self.coherent is None:
            object.__setattr__(self, "coherent", self.kind != "angle_mrt")
        if self.kind == "angle_mrt":
            if self.steer_u is None:
                raise ValueError("angle_mrt beams need steer_u (R, V)")
            steer = np.asarray(self.steer_u, dtype=np.float64)
            check_vehicle_finite("steer_u", steer, vehicle_axis=1)
            object.__setattr__(self, "steer_u", steer)
        if self.power_scale is not None:
            scale = np.asarray(self.power_scale, dtype=np.float64)
            check_vehicle_finite("power_scale", scale, vehicle_axis=1)
            if scale.min(initial=0.0) < 0.0 or scale.max(initial=0.0) > 1.0:
                raise ValueError("power_scale: expected values in [0, 1] (share of P_r/K per RU)")
            object.__setattr__(self, "power_scale", scale)
        if self.kind == "raw":
            if self.weights is None:
                raise ValueError("raw beams need weights (R, K, M)")
            object.__setattr__(self, "weights", np.asarray(self.weights, dtype=np.complex128))

    @property
    def raw_weights(self) -> np.ndarray:
        """(R, K, M) the weights of ``raw`` beams (the constructor checked they exist)."""
        if self.weights is None:
            raise ValueError(f"{self.kind} beams have no raw weights")
        return self.weights

    @property
    def steering(self) -> np.ndarray:
        """(R, V) the directions û of ``angle_mrt`` beams (the constructor checked they exist)."""
        if self.steer_u is None:
            raise ValueError(f"{self.kind} beams are not steered at predicted directions")
        return self.steer_u


def angle_mrt(steer_u: np.ndarray, power_scale: np.ndarray | None = None, coherent: bool = False) -> Beams:
    """Angle-MRT beams steered at predicted direction cosines steer_u (R, V) (MODEL 4)."""
    return Beams("angle_mrt", steer_u=steer_u, power_scale=power_scale, coherent=coherent)


def csi_mrt(power_scale: np.ndarray | None = None) -> Beams:
    """CSI-MRT beams f = √p h/‖h‖, coherent joint transmission (MODEL 4, 5)."""
    return Beams("csi_mrt", power_scale=power_scale)


def zero_forcing(power_scale: np.ndarray | None = None) -> Beams:
    """Local zero-forcing beams, nulls toward other RSUs' victims on the same RU (MODEL 12)."""
    return Beams("zf", power_scale=power_scale)


def raw_beams(weights: np.ndarray, coherent: bool = True) -> Beams:
    """Arbitrary beams (R, K, M) complex under Σ_k ‖f_rk‖² ≤ P_r (checked when evaluated)."""
    return Beams("raw", weights=weights, coherent=coherent)


def make_beams(kind: str, steer_u: np.ndarray | None = None, power_scale: np.ndarray | None = None,
               weights: np.ndarray | None = None) -> Beams:
    """Beams by name (``radio.beam``; 'single_rsu' is CSI-MRT over clusters of size 1, see serving_clusters)."""
    if kind == "single_rsu":
        kind = "csi_mrt"
    return Beams(kind, steer_u=steer_u, power_scale=power_scale, weights=weights)


def planned_beams(kind: str, rows: np.ndarray, predicted_u: Callable[[np.ndarray], np.ndarray],
                  steer_offset_u: np.ndarray | None = None, power_scale: np.ndarray | None = None) -> Beams:
    """The beams a radio plan asks for, toward the vehicles ``rows`` of a slot (MODEL 4, 12; ``radio.beam``).

    kind: 'angle_mrt' (steered at ``predicted_u(rows)`` (R, n), the direction cosines the RSUs' trackers predict,
    plus ``steer_offset_u[:, rows]`` if given, clipped to [−1, 1]), 'csi_mrt', 'zf', or 'single_rsu' (CSI-MRT from
    the nearest RSU only: see :func:`serving_subset`). ``power_scale`` (R, V): per-RU power share toward each
    vehicle, clipped to [0, 1]. Offsets and scales are indexed by the same rows as ``rows``.
    """
    scale = None if power_scale is None else np.clip(np.asarray(power_scale)[:, rows], 0.0, 1.0)
    if kind == "angle_mrt":
        steer = predicted_u(rows)
        if steer_offset_u is not None:
            steer = np.clip(steer + np.asarray(steer_offset_u)[:, rows], -1.0, 1.0)
        return Beams("angle_mrt", steer_u=steer, power_scale=scale)
    return make_beams(kind, power_scale=scale)


def serving_subset(kind: str, clusters: np.ndarray) -> np.ndarray:
    """The serving clusters (V, C) a beam kind uses: the nearest RSU alone for 'single_rsu', else all (MODEL 5)."""
    return clusters[:, :1] if kind == "single_rsu" else clusters


def project_power(weights: np.ndarray, rsu_power_w: float) -> np.ndarray:
    """Scale each RSU's beams (R, K, M) down, where needed, to Σ_k ‖f_rk‖² ≤ P_r (MODEL 4)."""
    total = np.sum(np.abs(weights) ** 2, axis=(1, 2))
    scale = np.sqrt(np.minimum(1.0, rsu_power_w / np.where(total > 0, total, 1.0)))
    return weights * scale[:, None, None]


class BeamResponse(NamedTuple):
    """Beam responses of a slot, indexed like :class:`StreamTable` entries (MODEL 5).

    amplitude:   (A, R) complex128, h_rvᵏᴴ f_rk for victim entry a = (v, k) and RSU r (0 where r is idle on k);
                 None when only powers were asked for
    power:       (A, R) float64, |h_rvᵏᴴ f_rk|²
    stream_gain: (S,) float64, |ā(u_rs)ᴴ f_rk|² of every stream toward its own vehicle (the sensing gain) [W]
    """

    amplitude: np.ndarray | None
    power: np.ndarray
    stream_gain: np.ndarray


def beam_responses(beams: Beams, table: StreamTable, pg: PairGeometry, config: RadioConfig,
                   coherent: bool) -> BeamResponse:
    """h_rvᵏᴴ f_rk for every active (v, k) and every RSU r, in closed form for MRT and ZF (MODEL 4, 5, 12).

    The beam gain toward each victim, |ā(u_rv)ᴴ f_rk|², times the path gain (λ/4πd_rv)² is the received
    power; the phases e^{j(φ_rs − φ_rv)} (CSI-aligned beams) or e^{−jφ_rv} (angle-MRT, raw) are formed only when
    the combining is coherent.
    """
    n_ru, n_rsu = table.server.shape
    n_veh = pg.d_m.shape[1]
    m = config.n_antennas
    server = table.entry_server
    has = server >= 0
    offsets = np.arange(n_rsu) * n_veh
    idx_rv = table.veh[:, None] + offsets
    idx_rs = np.maximum(server, 0) + offsets
    per_ru_w = config.rsu_power_w / n_ru
    p = per_ru_w * has if beams.power_scale is None else per_ru_w * has * beams.power_scale.take(idx_rs)
    d_rv = pg.d_m.take(idx_rv)
    path2 = (config.wavelength_m / (4.0 * np.pi)) ** 2 / (d_rv * d_rv)
    u_rv = pg.u.take(idx_rv)

    if beams.kind == "raw":
        _check_raw_power(beams.raw_weights, table, config)
        f = beams.raw_weights[np.arange(n_rsu), table.ru[:, None]]
        shape = np.einsum("arm,arm->ar", np.conj(steering_vector(u_rv, m)), f) * has
    else:
        t = u_rv - (beams.steering if beams.kind == "angle_mrt" else pg.u).take(idx_rs)
        if beams.kind == "zf":
            x, resid2 = _zf_projection(table, pg, m, u_rv, t)
            p = np.where(resid2 >= ZF_MIN_RESIDUAL * m, p, 0.0)
            shape = np.sqrt(p / np.maximum(resid2, ZF_MIN_RESIDUAL * m)) * x
        elif not coherent:
            gain = p * dirichlet_gain(t, m)
            return BeamResponse(None, path2 * gain, gain.take(table.stream_cell))
        else:
            shape = np.sqrt(p / m) * dirichlet_ratio(t, m) * np.exp(0.5j * np.pi * (m - 1) * t)
    gain = shape.real**2 + shape.imag**2
    amplitude = None
    if coherent:
        freq = config.carrier_hz + ru_offsets_hz(config).take(table.ru)[:, None]
        phase = -los_phase_rad(freq, d_rv)
        if beams.kind in ("csi_mrt", "zf"):
            phase = phase + los_phase_rad(freq, pg.d_m.take(idx_rs))
        amplitude = np.sqrt(path2) * np.exp(1j * phase) * shape
    return BeamResponse(amplitude, path2 * gain, gain.take(table.stream_cell))


def _check_raw_power(weights: np.ndarray, table: StreamTable, config: RadioConfig) -> None:
    n_ru, n_rsu = table.server.shape
    if weights.shape != (n_rsu, n_ru, config.n_antennas):
        raise ValueError(f"raw beams: expected weights of shape {(n_rsu, n_ru, config.n_antennas)}, "
                         f"got {weights.shape}")
    if not np.isfinite(weights).all():
        r, k = np.argwhere(~np.isfinite(weights).all(axis=2))[0]
        raise ValueError(f"raw beams: non-finite weights of RSU {r} on RU {k}")
    used = np.sum(np.abs(weights) ** 2, axis=2) * (table.server.T >= 0)
    total = used.sum(axis=1)
    if np.any(total > config.rsu_power_w * (1.0 + 1e-9)):
        r = int(np.argmax(total))
        raise ValueError(f"raw beams: RSU {r} radiates {total[r]:.4g} W > P_r = {config.rsu_power_w:.4g} W "
                         "(Σ_k ‖f_rk‖² ≤ P_r, MODEL 4); see project_power")


def _zf_projection(table: StreamTable, pg: PairGeometry, m: int, u_rv: np.ndarray, t_rs: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """ā_vᴴ P⊥ ā_s (A, R) and ‖P⊥ā_s‖² (A, R) for local ZF (MODEL 12); see :func:`_zf_residuals`."""
    resid, resid2 = _zf_residuals(table, pg, m)
    ka = table.ru
    x = np.einsum("arm,arm->ar", np.conj(steering_vector(u_rv, m)), resid[ka])
    return x, resid2[ka]


def _zf_residuals(table: StreamTable, pg: PairGeometry, m: int) -> tuple[np.ndarray, np.ndarray]:
    """P⊥ā_s (K, R, M) complex and ‖P⊥ā_s‖² (K, R) of every RSU's ZF beam on every RU (MODEL 12).

    P⊥ = I − B B⁺ projects out B, the steering vectors seen from r of the other vehicles active on the
    stream's RU (length-M vectors, one pseudo-inverse per RSU and RU with cut-off ZF_RCOND; ZF is a baseline,
    not a hot path).
    """
    n_ru, n_rsu = table.server.shape
    n_slots = table.n_slots
    rr = np.arange(n_rsu)
    victims = np.full((n_ru, n_slots), -1, dtype=np.int64)
    victims[table.ru, table.slot] = table.veh
    own = table.server_slot
    mask = (victims[:, None, :] >= 0) & (own[:, :, None] >= 0) & (np.arange(n_slots) != own[:, :, None])
    u_null = pg.u[rr[None, :, None], np.maximum(victims, 0)[:, None, :]]
    basis = np.swapaxes(steering_vector(u_null, m) * mask[..., None], -1, -2)
    a_s = steering_vector(pg.u[rr[None, :], np.maximum(table.server, 0)], m)
    coef = np.einsum("krjm,krm->krj", np.linalg.pinv(basis, ZF_RCOND), a_s)
    resid = a_s - np.einsum("krmj,krj->krm", basis, coef)
    resid2 = np.sum(resid.real**2 + resid.imag**2, axis=-1)
    return resid, resid2


def beam_gain_toward(beams: Beams, table: StreamTable, pg: PairGeometry, config: RadioConfig, rsu: np.ndarray,
                     ru: np.ndarray, u: np.ndarray) -> np.ndarray:
    """|ā(u)ᴴ f_rk|² [W] of the stream beam RSU ``rsu`` forms on RU ``ru`` toward direction cosine ``u``, 0 where
    the RSU is idle on that RU (MODEL 4, 12); rsu, ru, u (L,), returns (L,) float64.

    The same beams as :func:`beam_responses`, probed at any direction (e.g. a sensing target that is not a
    victim of the RU): p·D_M²/M for MRT (steered at û or at the served vehicle's true u), p·|ā(u)ᴴP⊥ā_s|²/‖P⊥ā_s‖²
    for ZF, |ā(u)ᴴw|² for raw weights.
    """
    n_ru = table.server.shape[0]
    m = config.n_antennas
    served = table.server[ru, rsu]
    has = served >= 0
    s = np.maximum(served, 0)
    if beams.kind == "raw":
        f = beams.raw_weights[rsu, ru]
        x = np.einsum("lm,lm->l", np.conj(steering_vector(u, m)), f)
        return (x.real**2 + x.imag**2) * has
    p = config.rsu_power_w / n_ru * has
    if beams.power_scale is not None:
        p = p * beams.power_scale[rsu, s]
    if beams.kind == "angle_mrt":
        return p * dirichlet_gain(u - beams.steering[rsu, s], m)
    if beams.kind == "csi_mrt":
        return p * dirichlet_gain(u - pg.u[rsu, s], m)
    resid, resid2 = _zf_residuals(table, pg, m)
    x = np.einsum("lm,lm->l", np.conj(steering_vector(u, m)), resid[ru, rsu])
    r2 = resid2[ru, rsu]
    p = np.where(r2 >= ZF_MIN_RESIDUAL * m, p, 0.0)
    return p / np.maximum(r2, ZF_MIN_RESIDUAL * m) * (x.real**2 + x.imag**2)
