"""One short-term slot of the radio layer: ``evaluate_slot`` and its outcome (MODEL 2–6).

``evaluate_slot(geometry, beams, allocation, config, rng)`` computes, for one slot, the geometry of every
RSU–vehicle pair, the SINR of every active (vehicle, RU) entry, the rate of every CAV, and for every sensed
pair (an RSU beaming toward a vehicle on at least one RU) the echo SNR, the four CRBs, the 20 dB detection
decision, noisy estimates and the horizontal-position estimate, fused per vehicle. The cost follows OFDMA:
O(R·V) geometry plus O(K·R·victims per RU) radio, no V×V×K×M tensors.

Noise draws: one ``rng.standard_normal((3, P))`` call per slot, rows (d, u, v_r), column p for pair p (pairs
ordered by RSU, then vehicle); drawn for every pair, detected or not, so the stream of draws depends only on P.

Two optional inputs serve the MODEL 12 benchmarks on the same radio layer (without them the result is
bit-identical to the plain slot):

* ``overlay`` (:class:`~isac_cosim.radio.overlay.SensingOverlay`, liu_lite): dedicated angle-MRT sensing beams on
  chosen (RSU, RU) cells; extra interference in power at the RU's victims, extra illumination (and sensed pairs)
  for the targets;
* ``noma`` (:class:`~isac_cosim.radio.noma.NomaPairs`, dou_lite): declared pairs share one beam per RSU and RU,
  with the SIC SINRs of MODEL 12 (far user a_f, near user 1 − a_f, the near user cancelling the far signal).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from isac_cosim.config import RadioConfig
from isac_cosim.errors import UserError
from isac_cosim.radio import sensing
from isac_cosim.radio.allocation import Allocation, StreamTable, check_pairs, stream_table
from isac_cosim.radio.beams import BeamResponse, Beams, beam_responses
from isac_cosim.radio.channel import ru_offsets_hz
from isac_cosim.radio.comms import entry_signal_interference, entry_sinr, rate_bps
from isac_cosim.radio.geometry import PairGeometry, SlotGeometry, pair_geometry, position_gradients, position_xy
from isac_cosim.radio.noma import NomaPairs, check_noma_beams, noma_entry_terms
from isac_cosim.radio.overlay import SensingOverlay, check_overlay_power, overlay_effect

_TINY_W = 1e-300
"""Added to the per-RU beam gains used as B_rms² weights: equal weights when a pair receives no power."""


@dataclass(frozen=True)
class RadioOutcome:
    """Everything the radio layer computes for one short-term slot. R RSUs, V vehicles, K RUs, P sensed pairs.

    Geometry (MODEL 2), (R, V) float64: ``d_m``, ``u``, ``v_r_mps``.

    Communication (MODEL 5):
      sinr:     (V, K) float64, linear Γ_vᵏ on every ρ = 1 entry (HDVs included), NaN where ρ_vᵏ = 0
      rate_bps: (V,) float64, R_v = Σ_k ρ_vᵏ w log₂(1 + Γ_vᵏ) for CAVs; 0 for HDVs (nobody decodes them)
      coherent: whether joint transmission was combined coherently

    Sensing (MODEL 6), one row per (RSU, vehicle) pair the RSU beams toward (a stream toward v, or an overlay
    sensing beam aimed at v, MODEL 12), ordered by (RSU, vehicle):
      pair_rsu, pair_veh: (P,) int64
      n_ru:               (P,) int64, RUs in 𝓣_rv (the RUs on which r streams to v or aims a sensing beam at v)
      G:                  (P,) int64, resource elements |𝓣_rv|·N_s = n_ru·Q·N_s
      beam_gain_w:        (P,) float64, Σ over the pair's RUs of the beam gain |ā(u_rv)ᴴ f_rk|² [W] (all beams r
                          sends toward v on those RUs; MODEL 4/6)
      snr_echo_tot:       (P,) float64, linear SNR_tot
      brms2_hz2:          (P,) float64, B_rms² of the pair's tones
      crb_u, crb_theta_rad2, crb_d_m2, crb_vr_m2ps2: (P,) float64 (inf where SNR_tot = 0)
      detected:           (P,) bool, SNR_tot ≥ detection_snr_db (20 dB)
      var_u, var_theta_rad2, var_d_m2, var_vr_m2ps2: (P,) float64, CRB + floor² (the u floor is floor_θ²(1−u²))
      d_hat_m, u_hat, theta_hat_rad, vr_hat_mps: (P,) float64, truth + N(0, var); NaN where not detected;
                          u_hat is clipped to [−1, 1]; d_hat is NaN also when B_rms = 0 (one tone: no range)
      xy_hat_m:           (P, 2) float64, horizontal position from (d_hat, u_hat) (MODEL 2) on the true side of
                          the array axis (a ULA cannot tell the sides apart); NaN without a range estimate

    Fusion per vehicle (MODEL 2, 6), inverse-covariance weighting over the RSUs that detected (and ranged) it,
    each with the covariance J·diag(var_d, var_u)·Jᵀ of MODEL 2 (J at the true (d, u)):
      est_xy_m: (V, 2), est_cov_xy_m2: (V, 2, 2) float64, NaN where est_valid is False; est_valid: (V,) bool
    """

    d_m: np.ndarray
    u: np.ndarray
    v_r_mps: np.ndarray
    sinr: np.ndarray
    rate_bps: np.ndarray
    coherent: bool
    pair_rsu: np.ndarray
    pair_veh: np.ndarray
    n_ru: np.ndarray
    G: np.ndarray
    beam_gain_w: np.ndarray
    snr_echo_tot: np.ndarray
    brms2_hz2: np.ndarray
    crb_u: np.ndarray
    crb_theta_rad2: np.ndarray
    crb_d_m2: np.ndarray
    crb_vr_m2ps2: np.ndarray
    detected: np.ndarray
    var_u: np.ndarray
    var_theta_rad2: np.ndarray
    var_d_m2: np.ndarray
    var_vr_m2ps2: np.ndarray
    d_hat_m: np.ndarray
    u_hat: np.ndarray
    theta_hat_rad: np.ndarray
    vr_hat_mps: np.ndarray
    xy_hat_m: np.ndarray
    est_xy_m: np.ndarray
    est_cov_xy_m2: np.ndarray
    est_valid: np.ndarray


def check_slot_inputs(geometry: SlotGeometry, beams: Beams, allocation: Allocation, config: RadioConfig,
                      overlay: SensingOverlay | None = None, noma: NomaPairs | None = None) -> None:
    """Shape, numerology, overlay and NOMA-pair checks shared by :func:`evaluate_slot` and the reference."""
    n_rsu, n_veh, n_ru = geometry.n_rsus, geometry.n_vehicles, config.n_resource_units
    if config.n_tones % n_ru:
        raise UserError(f"radio.n_resource_units: {n_ru} does not divide n_tones = {config.n_tones} (MODEL 3)")
    if allocation.rho.shape != (n_veh, n_ru):
        raise ValueError(f"allocation.rho: expected shape ({n_veh}, {n_ru}), got {allocation.rho.shape}")
    for name in ("steer_u", "power_scale"):
        arr = getattr(beams, name)
        if arr is not None and arr.shape != (n_rsu, n_veh):
            raise ValueError(f"beams.{name}: expected shape ({n_rsu}, {n_veh}), got {arr.shape}")
    if overlay is not None:
        overlay.check(n_rsu, n_ru, n_veh)
    if noma is not None:
        check_pairs(allocation, noma)
        check_noma_beams(beams, noma)


def evaluate_slot(geometry: SlotGeometry, beams: Beams, allocation: Allocation, config: RadioConfig,
                  rng: np.random.Generator, overlay: SensingOverlay | None = None,
                  noma: NomaPairs | None = None) -> RadioOutcome:
    """Evaluate one short-term slot (MODEL 2–6, 12); see :class:`RadioOutcome` for the arrays returned.

    overlay: dedicated sensing beams (liu_lite, MODEL 12), see :mod:`isac_cosim.radio.overlay`;
    noma:    declared NOMA pairs (dou_lite, MODEL 12), see :mod:`isac_cosim.radio.noma`; the allocation must give
             both vehicles of a pair the same cluster and RUs (``pair_allocation``), and angle-MRT beams the same
             steer_u columns (``noma_beams``).

    Raises OfdmaError (a UserError) if the allocation breaks the OFDMA rule (declared pairs excepted) or a pair is
    inconsistent, ValueError for a malformed overlay or pair beams, NumericalError naming the vehicle index for
    non-finite inputs or a vehicle at an RSU's position.
    """
    terms = _slot_terms(geometry, beams, allocation, config, overlay, noma)
    return _sense(geometry, terms, bool(beams.coherent), config, rng)


def slot_sinr(geometry: SlotGeometry, beams: Beams, allocation: Allocation, config: RadioConfig,
              rng: np.random.Generator, overlay: SensingOverlay | None = None,
              noma: NomaPairs | None = None) -> np.ndarray:
    """The (V, K) SINR Γ of :func:`evaluate_slot` with the same arguments (NaN where ρ = 0), without the sensing
    (MODEL 5, 6): for the first passes of the two-pass procedures (``radio/procedures.py``), which only measure.

    Same checks and errors as :func:`evaluate_slot`, and it draws from ``rng`` exactly what :func:`evaluate_slot`
    draws (one ``standard_normal((3, P))``), so the stream is left where the full evaluation leaves it.
    """
    terms = _slot_terms(geometry, beams, allocation, config, overlay, noma)
    is_pair = np.zeros(geometry.n_rsus * geometry.n_vehicles, dtype=bool)
    is_pair[terms.row_rsu * geometry.n_vehicles + terms.row_veh] = True
    rng.standard_normal((3, int(np.count_nonzero(is_pair))))
    return terms.sinr


class _SlotTerms(NamedTuple):
    """What the sensing of a slot needs from its communication part: the pair geometry, the SINR (V, K) and rate
    (V,), and one row per (RSU, vehicle, RU) illumination (S,): RSU, vehicle, RU and per-RU beam gain [W]."""

    pg: PairGeometry
    sinr: np.ndarray
    rate: np.ndarray
    row_rsu: np.ndarray
    row_veh: np.ndarray
    row_ru: np.ndarray
    gain: np.ndarray


def _slot_terms(geometry: SlotGeometry, beams: Beams, allocation: Allocation, config: RadioConfig,
                overlay: SensingOverlay | None, noma: NomaPairs | None) -> _SlotTerms:
    """Checks, geometry, streams, beam responses, SINR and rate of a slot (MODEL 2–5, 12)."""
    check_slot_inputs(geometry, beams, allocation, config, overlay, noma)
    n_veh, n_ru = geometry.n_vehicles, config.n_resource_units
    pg = pair_geometry(geometry)
    table = stream_table(allocation, geometry.n_rsus, noma)
    resp = _responses(beams, table, pg, config)
    if overlay is not None or noma is not None:
        return _extended_terms(geometry, beams, pg, table, resp, config, overlay, noma)
    gamma = entry_sinr(table, resp.amplitude, resp.power, config.noise_ru_w)
    sinr = np.full((n_veh, n_ru), np.nan)
    sinr[table.veh, table.ru] = gamma
    rate = np.where(geometry.is_cav, rate_bps(table.veh, gamma, config.ru_bandwidth_hz, n_veh), 0.0)
    return _SlotTerms(pg, sinr, rate, table.stream_rsu, table.veh[table.stream_entry],
                      table.ru.take(table.stream_entry), resp.stream_gain)


def _extended_terms(geometry: SlotGeometry, beams: Beams, pg: PairGeometry, table: StreamTable,
                    resp: BeamResponse, config: RadioConfig, overlay: SensingOverlay | None,
                    noma: NomaPairs | None) -> _SlotTerms:
    """The slot with sensing overlays and/or NOMA pairs (MODEL 12); same contract as the plain path.

    Overlays scale the stream beams of their cells by 1 − share (amplitudes by its square root), add the
    sensing beams' power to the victims' interference and to the illumination of the vehicles r senses on the
    cell, and add sensing rows for targets not served there. NOMA pairs replace Γ = S/(I + σ²) by the SIC SINRs.
    """
    n_veh, n_ru, n_rsu = geometry.n_vehicles, config.n_resource_units, geometry.n_rsus
    amplitude, power, stream_gain = resp
    noise: float | np.ndarray = config.noise_ru_w
    row_rsu, row_veh, row_ru = table.stream_rsu, table.veh.take(table.stream_entry), table.ru.take(table.stream_entry)
    if overlay is not None:
        check_overlay_power(beams, table, overlay, config)
        effect = overlay_effect(overlay, beams, table, pg, config, None if noma is None else noma.partner(n_veh))
        scale = effect.comm_scale.reshape(n_ru, n_rsu).take(table.ru, axis=0)
        power = power * scale
        if amplitude is not None:
            amplitude = amplitude * np.sqrt(scale)
        stream_gain = stream_gain * effect.comm_scale.take(row_ru * n_rsu + row_rsu) + effect.stream_gain
        noise = noise + effect.interference_w
        row_rsu = np.concatenate([row_rsu, effect.target_rsu])
        row_veh = np.concatenate([row_veh, effect.target_veh])
        row_ru = np.concatenate([row_ru, effect.target_ru])
        stream_gain = np.concatenate([stream_gain, effect.target_gain])
    if noma is not None:
        beam_slot, signal_share, self_share = noma_entry_terms(table, noma, n_veh)
        signal, interference = entry_signal_interference(table, amplitude, power, beam_slot)
        gamma = signal_share * signal / (self_share * signal + interference + noise)
    else:
        signal, interference = entry_signal_interference(table, amplitude, power)
        gamma = signal / (interference + noise)
    sinr = np.full((n_veh, n_ru), np.nan)
    sinr[table.veh, table.ru] = gamma
    rate = np.where(geometry.is_cav, rate_bps(table.veh, gamma, config.ru_bandwidth_hz, n_veh), 0.0)
    return _SlotTerms(pg, sinr, rate, row_rsu, row_veh, row_ru, stream_gain)


def _responses(beams: Beams, table: StreamTable, pg: PairGeometry, config: RadioConfig) -> BeamResponse:
    if table.ru.size == 0:
        empty = np.zeros((0, table.server.shape[1]))
        return BeamResponse(empty.astype(np.complex128) if beams.coherent else None, empty, np.zeros(0))
    return beam_responses(beams, table, pg, config, bool(beams.coherent))


def _sense(geometry: SlotGeometry, terms: _SlotTerms, coherent: bool, config: RadioConfig,
           rng: np.random.Generator) -> RadioOutcome:
    """Sensing of every pair an RSU beams toward (MODEL 6).

    One row per (RSU, vehicle, RU) illumination in ``terms``, each (S,): row_rsu, row_veh, row_ru int64 and the
    per-RU beam gain ``gain`` [W] (|ā(u_rv)ᴴ f_rk|², summed over the beams r transmits on the RU); no (RSU,
    vehicle, RU) twice.
    """
    pg, sinr, rate, row_rsu, row_veh, row_ru, gain = terms
    n_veh = geometry.n_vehicles
    key = row_rsu * n_veh + row_veh
    is_pair = np.zeros(geometry.n_rsus * n_veh, dtype=bool)
    is_pair[key] = True
    pairs = is_pair.nonzero()[0]
    n_pairs = pairs.size
    inv = (is_pair.cumsum() - 1).take(key)
    pr, pv = np.divmod(pairs, n_veh)

    f = ru_offsets_hz(config).take(row_ru)
    w = gain + _TINY_W
    wsum = np.bincount(inv, weights=w, minlength=n_pairs)
    dev = f - (np.bincount(inv, weights=w * f, minlength=n_pairs) / wsum).take(inv)
    n_ru = np.bincount(inv, minlength=n_pairs)
    between = np.bincount(inv, weights=w * dev * dev, minlength=n_pairs) / wsum
    between[n_ru <= 1] = 0.0
    brms2 = between + sensing.ru_bandwidth_rms2_hz2(config)

    truth = np.array([pg.d_m.take(pairs), pg.u.take(pairs), pg.v_r_mps.take(pairs)])
    d, u, vr = truth
    beta2 = sensing.echo_beta2(d, config.wavelength_m, config.rcs_m2)
    gain_sum = np.bincount(inv, weights=gain, minlength=n_pairs)
    snr = sensing.echo_snr_tot(beta2, gain_sum, config)
    with np.errstate(divide="ignore", invalid="ignore"):
        crb_u, crb_th, crb_d, crb_v = sensing.crbs(snr, brms2, u, config)
    var_u, var_th, var_d, var_v = sensing.estimate_variances(crb_u, crb_th, crb_d, crb_v, u, config)
    detected = snr >= sensing.detection_threshold(config)

    est = truth + np.sqrt(np.array([var_d, var_u, var_v])) * rng.standard_normal((3, n_pairs))
    np.minimum(np.maximum(est[1], -1.0, out=est[1]), 1.0, out=est[1])
    est = np.where(detected, est, np.nan)
    ranged = detected & (var_d < np.inf)
    est[0, ~ranged] = np.nan
    d_hat, u_hat, vr_hat = est

    diff = geometry.veh_pos_m.take(pv, axis=0) - geometry.rsu_pos_m.take(pr, axis=0)
    axis_xy = geometry.rsu_axis[:, :2].take(pr, axis=0)
    rsu_xy = geometry.rsu_pos_m[:, :2].take(pr, axis=0)
    side = (diff[:, 1] * axis_xy[:, 0] >= diff[:, 0] * axis_xy[:, 1]) * 2.0 - 1.0
    xy_hat = position_xy(d_hat, u_hat, diff[:, 2], side, rsu_xy, axis_xy)
    grad_d, grad_u = position_gradients(diff[:, :2], d, u, axis_xy)
    est_xy, est_cov, est_valid = sensing.fuse_positions(pv, xy_hat, grad_d, grad_u, ranged / var_d, ranged / var_u,
                                                        rsu_xy, n_veh)
    return RadioOutcome(
        d_m=pg.d_m, u=pg.u, v_r_mps=pg.v_r_mps, sinr=sinr, rate_bps=rate, coherent=coherent,
        pair_rsu=pr, pair_veh=pv, n_ru=n_ru, G=n_ru * config.tones_per_ru * config.n_symbols,
        beam_gain_w=gain_sum, snr_echo_tot=snr, brms2_hz2=brms2, crb_u=crb_u, crb_theta_rad2=crb_th, crb_d_m2=crb_d,
        crb_vr_m2ps2=crb_v, detected=detected, var_u=var_u, var_theta_rad2=var_th, var_d_m2=var_d,
        var_vr_m2ps2=var_v, d_hat_m=d_hat, u_hat=u_hat, theta_hat_rad=np.arccos(u_hat), vr_hat_mps=vr_hat,
        xy_hat_m=xy_hat, est_xy_m=est_xy, est_cov_xy_m2=est_cov, est_valid=est_valid)
