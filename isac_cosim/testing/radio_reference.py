"""Plain-loop reference of one short-term slot, written for clarity, not speed (MODEL 2–6, 12).

Every quantity is computed the textbook way, one RSU, vehicle, RU and tone at a time: explicit length-M
channel and beam vectors and their inner products ``np.vdot(h, f)``, an explicit list of tones for the echo SNR
and B_rms², the MODEL 2 Jacobian J and 2×2 matrix inverses for the position covariance and the fusion. The tests
and ``scripts/bench_radio.py`` check
:func:`isac_cosim.radio.slot.evaluate_slot` against it; it consumes the generator exactly like
``evaluate_slot`` (one ``standard_normal((3, P))`` draw, pairs ordered by RSU, then vehicle).

MODEL 12 extensions, written out the same way: a sensing overlay is an explicit vector w_s = √p_s ā(û)/√M next
to the (1 − share)-scaled stream beam, its power added at every victim and to the illumination of every vehicle
the RSU senses on that RU; a NOMA pair is one beam per RSU (the far user's), with the SIC SINRs evaluated from the
pair beam's received power S and the other beams' interference I.
"""

from __future__ import annotations

import cmath
import math
from typing import Any

import numpy as np

from isac_cosim.config import SPEED_OF_LIGHT_MPS, RadioConfig
from isac_cosim.radio.allocation import Allocation, OfdmaError
from isac_cosim.radio.beams import ZF_MIN_RESIDUAL, ZF_RCOND, Beams
from isac_cosim.radio.channel import los_phase_rad
from isac_cosim.radio.geometry import SlotGeometry
from isac_cosim.radio.noma import NomaPairs
from isac_cosim.radio.overlay import SensingOverlay
from isac_cosim.radio.slot import RadioOutcome, check_slot_inputs


def steering(u: float, m: int) -> np.ndarray:
    """ā(u) = [e^{−jπ·i·u}]_i, i < M (MODEL 4)."""
    return np.exp(-1j * math.pi * u * np.arange(m))


def reference_slot(geometry: SlotGeometry, beams: Beams, allocation: Allocation, config: RadioConfig,
                   rng: np.random.Generator, overlay: SensingOverlay | None = None,
                   noma: NomaPairs | None = None) -> RadioOutcome:
    """Same contract as :func:`isac_cosim.radio.slot.evaluate_slot`, by plain loops."""
    check_slot_inputs(geometry, beams, allocation, config, overlay, noma)
    n_rsu, n_veh, n_ru, m = geometry.n_rsus, geometry.n_vehicles, config.n_resource_units, config.n_antennas
    lam, c = config.wavelength_m, SPEED_OF_LIGHT_MPS
    q_tones = config.tones_per_ru
    rsu_pos, rsu_axis = geometry.rsu_pos_m.tolist(), geometry.rsu_axis.tolist()
    veh_pos, veh_vel = geometry.veh_pos_m.tolist(), geometry.veh_vel_mps.tolist()

    # MODEL 2: distance, direction cosine, closing speed, perpendicular offset, height difference.
    d = [[0.0] * n_veh for _ in range(n_rsu)]
    u = [[0.0] * n_veh for _ in range(n_rsu)]
    vr = [[0.0] * n_veh for _ in range(n_rsu)]
    perp = [[0.0] * n_veh for _ in range(n_rsu)]
    dz = [[0.0] * n_veh for _ in range(n_rsu)]
    for r in range(n_rsu):
        ex, ey, ez = rsu_axis[r]
        for v in range(n_veh):
            diff = [veh_pos[v][i] - rsu_pos[r][i] for i in range(3)]
            d[r][v] = math.sqrt(diff[0] ** 2 + diff[1] ** 2 + diff[2] ** 2)
            u[r][v] = (ex * diff[0] + ey * diff[1] + ez * diff[2]) / d[r][v]
            vr[r][v] = -(veh_vel[v][0] * diff[0] + veh_vel[v][1] * diff[1] + veh_vel[v][2] * diff[2]) / d[r][v]
            perp[r][v] = -ey * diff[0] + ex * diff[1]
            dz[r][v] = diff[2]

    # MODEL 5: who each RSU serves on each RU, and the OFDMA rule (a NOMA near user rides on its far user's beam).
    rho = allocation.rho.tolist()
    cluster = [[int(r) for r in row if r >= 0] for row in allocation.clusters.tolist()]
    rides_on: dict[int, int] = {}
    carries: dict[int, int] = {}
    far_share: dict[int, float] = {}
    if noma is not None:
        for n, f, a in zip(noma.near.tolist(), noma.far.tolist(), noma.far_share.tolist()):
            rides_on[n], carries[f], far_share[n], far_share[f] = f, n, a, a
    served: dict[tuple[int, int], int] = {}
    for v in range(n_veh):
        if v in rides_on:
            continue
        for k in range(n_ru):
            if rho[v][k]:
                for r in cluster[v]:
                    if (r, k) in served:
                        raise OfdmaError(f"OFDMA rule broken: RSU {r} would carry vehicles {served[(r, k)]} and {v} "
                                         f"on RU {k}")
                    served[(r, k)] = v
    for v, f in rides_on.items():
        for k in range(n_ru):
            if rho[v][k]:
                for r in cluster[v]:
                    if served.get((r, k)) != f:
                        raise OfdmaError(f"NOMA near user {v} on RU {k} at RSU {r} without its far user {f}")
    sensing_beam: dict[tuple[int, int], tuple[int, float, float]] = {}
    if overlay is not None:
        for r, k, t, sh, su in zip(overlay.rsu.tolist(), overlay.ru.tolist(), overlay.target.tolist(),
                                   overlay.share.tolist(), overlay.steer_u.tolist()):
            sensing_beam[(r, k)] = (t, sh, su)
    active = {k: [v for v in range(n_veh) if rho[v][k]] for k in range(n_ru)}
    ru_freq = [config.carrier_hz + (k - (n_ru - 1) / 2) * config.ru_bandwidth_hz for k in range(n_ru)]

    def alpha(r: int, v: int, k: int) -> complex:
        """α_rvᵏ = λ/(4πd)·e^{+j2π f_k d/c}, the phase reduced mod 2π in float64 (MODEL 4)."""
        return lam / (4 * math.pi * d[r][v]) * cmath.exp(1j * float(los_phase_rad(ru_freq[k], d[r][v])))

    def channel(r: int, v: int, k: int) -> np.ndarray:
        return alpha(r, v, k) * steering(u[r][v], m)

    def beam(r: int, k: int) -> np.ndarray:
        if (r, k) not in served:
            return np.zeros(m, dtype=np.complex128)
        v = served[(r, k)]
        if beams.kind == "raw":
            return beams.raw_weights[r, k]
        scale = 1.0 if beams.power_scale is None else float(beams.power_scale[r, v])
        p = config.rsu_power_w / n_ru * scale
        if beams.kind == "angle_mrt":
            return math.sqrt(p / m) * steering(float(beams.steering[r, v]), m)
        h = channel(r, v, k)
        if beams.kind == "csi_mrt":
            return math.sqrt(p) * h / np.linalg.norm(h)
        others = [steering(u[r][w], m) for w in active[k] if w != v]
        proj = np.eye(m, dtype=np.complex128)
        if others:
            b = np.column_stack(others)
            proj = proj - b @ np.linalg.pinv(b, ZF_RCOND)
        a_s = steering(u[r][v], m)
        if np.vdot(a_s, proj @ a_s).real < ZF_MIN_RESIDUAL * m:
            return np.zeros(m, dtype=np.complex128)
        w = proj @ h
        return math.sqrt(p) * w / np.linalg.norm(w)

    f = {(r, k): beam(r, k) for r in range(n_rsu) for k in range(n_ru)}
    if beams.kind == "raw":
        for r in range(n_rsu):
            total = sum(np.linalg.norm(f[(r, k)]) ** 2 for k in range(n_ru) if (r, k) in served)
            if total > config.rsu_power_w * (1.0 + 1e-9):
                raise ValueError(f"raw beams: RSU {r} radiates {total:.4g} W > P_r")

    # MODEL 12 liu_lite: the stream beam keeps (1 − share) of its power, the sensing beam w_s takes share·P_r/K.
    w_s: dict[tuple[int, int], np.ndarray] = {}
    for (r, k), (_, sh, su) in sensing_beam.items():
        f[(r, k)] = math.sqrt(1.0 - sh) * f[(r, k)]
        w_s[(r, k)] = math.sqrt(sh * config.rsu_power_w / n_ru / m) * steering(su, m)
    if beams.kind == "raw" and w_s:
        for r in range(n_rsu):
            total = sum(np.linalg.norm(f[(r, k)]) ** 2 for k in range(n_ru) if (r, k) in served)
            total += sum(np.linalg.norm(w) ** 2 for (rr, _), w in w_s.items() if rr == r)
            if total > config.rsu_power_w * (1.0 + 1e-9):
                raise ValueError(f"raw beams: RSU {r} radiates {total:.4g} W with its sensing beams > P_r")

    # MODEL 5: SINR of every (vehicle, RU) entry, coherent or non-coherent joint transmission; rates.
    # MODEL 12: the beams on RU k are those of the vehicles that are not NOMA near users; a near user's data ride
    # on its far user's beam. Sensing beams add their power to everyone's interference.
    sinr = np.full((n_veh, n_ru), np.nan)
    for k in range(n_ru):
        beam_owners = [w for w in active[k] if w not in rides_on]
        for v in active[k]:
            h_v = {r: channel(r, v, k) for r in range(n_rsu)}
            mine = rides_on.get(v, v)

            def received(sender: int, h_v: dict = h_v, k: int = k) -> list[complex]:
                return [complex(np.vdot(h_v[r], f[(r, k)])) for r in cluster[sender]]

            if beams.coherent:
                signal = abs(sum(received(mine))) ** 2
                interference = sum(abs(sum(received(w))) ** 2 for w in beam_owners if w != mine)
            else:
                signal = sum(abs(x) ** 2 for x in received(mine))
                interference = sum(abs(x) ** 2 for w in beam_owners if w != mine for x in received(w))
            interference += sum(abs(complex(np.vdot(h_v[r], w))) ** 2 for (r, kk), w in w_s.items() if kk == k)
            if v in carries:  # a far user: the near user's signal is noise to it
                a = far_share[v]
                sinr[v, k] = a * signal / ((1 - a) * signal + interference + config.noise_ru_w)
            elif v in rides_on:  # a near user: it cancels the far user's signal (SIC)
                sinr[v, k] = (1 - far_share[v]) * signal / (interference + config.noise_ru_w)
            else:
                sinr[v, k] = signal / (interference + config.noise_ru_w)
    rate = np.zeros(n_veh)
    for v in range(n_veh):
        if geometry.is_cav[v]:
            rate[v] = sum(config.ru_bandwidth_hz * math.log2(1.0 + sinr[v, k]) for k in range(n_ru) if rho[v][k])

    # MODEL 6: echo SNR over the explicit tone list, CRBs, detection, estimates. RSU r senses v on RU k if it
    # beams toward v there: v's (or v's pair's) stream, or a sensing beam aimed at v (MODEL 12).
    def senses(r: int, v: int, k: int) -> bool:
        owner = served.get((r, k))
        aimed = (r, k) in sensing_beam and sensing_beam[(r, k)][0] == v
        return owner is not None and (owner == v or carries.get(owner) == v) or aimed

    sensed = {(r, v) for (r, _), v in served.items()}
    sensed |= {(r, carries[v]) for (r, _), v in served.items() if v in carries}
    sensed |= {(r, t) for (r, _), (t, _, _) in sensing_beam.items()}
    pairs = sorted(sensed)
    n_pairs = len(pairs)
    z = rng.standard_normal((3, n_pairs)).tolist()
    floor_th = math.radians(config.floor_angle_deg)
    t_rms2 = config.symbol_s**2 * (config.n_symbols**2 - 1) / 12.0
    rows = []
    for p, (r, v) in enumerate(pairs):
        a = steering(u[r][v], m)
        tones_hz, tone_gain = [], []
        n_rus = 0
        for k in range(n_ru):
            if senses(r, v, k):
                n_rus += 1
                gain = abs(np.vdot(a, f[(r, k)] / math.sqrt(q_tones))) ** 2
                if (r, k) in w_s:
                    gain += abs(np.vdot(a, w_s[(r, k)] / math.sqrt(q_tones))) ** 2
                for q in range(q_tones):
                    tones_hz.append(((k * q_tones + q) - (config.n_tones - 1) / 2) * config.tone_spacing_hz)
                    tone_gain.append(gain)
        beta2 = lam**2 * config.rcs_m2 / ((4 * math.pi) ** 3 * d[r][v] ** 4)
        snr = m * config.n_symbols * beta2 * sum(tone_gain) / config.noise_tone_w
        weight = tone_gain if sum(tone_gain) > 0 else [1.0] * len(tone_gain)
        base = tones_hz[0]
        mean = sum(w * (t - base) for w, t in zip(weight, tones_hz)) / sum(weight)
        brms2 = sum(w * (t - base - mean) ** 2 for w, t in zip(weight, tones_hz)) / sum(weight)
        inv_snr = 1 / snr if snr > 0 else math.inf
        crb_u = 6 / (math.pi**2 * (m * m - 1)) * inv_snr
        crb_th = crb_u / (1 - u[r][v] ** 2) if abs(u[r][v]) < 1 else math.inf
        crb_d = c**2 / (32 * math.pi**2 * brms2) * inv_snr if brms2 > 0 else math.inf
        crb_v = lam**2 / (32 * math.pi**2 * t_rms2) * inv_snr
        row: dict[str, Any] = dict(n_ru=n_rus, gain=sum(tone_gain), snr=snr, brms2=brms2, crb_u=crb_u, crb_th=crb_th,
                                   crb_d=crb_d, crb_v=crb_v,
                   var_u=crb_u + floor_th**2 * (1 - u[r][v] ** 2), var_th=crb_th + floor_th**2,
                   var_d=crb_d + config.floor_range_m**2, var_v=crb_v + config.floor_speed_mps**2,
                   detected=snr >= 10 ** (config.detection_snr_db / 10), d_hat=math.nan, u_hat=math.nan,
                   th_hat=math.nan, v_hat=math.nan, x_hat=math.nan, y_hat=math.nan, cov=None)
        if row["detected"]:
            u_hat = min(1.0, max(-1.0, u[r][v] + math.sqrt(row["var_u"]) * z[1][p]))
            row.update(u_hat=u_hat, th_hat=math.acos(u_hat), v_hat=vr[r][v] + math.sqrt(row["var_v"]) * z[2][p])
            if math.isfinite(row["var_d"]):
                d_hat = d[r][v] + math.sqrt(row["var_d"]) * z[0][p]
                ex, ey = rsu_axis[r][0], rsu_axis[r][1]
                side = 1.0 if perp[r][v] >= 0 else -1.0
                nx, ny = -side * ey, side * ex
                s_hat = d_hat * u_hat
                q_hat = math.sqrt(max(d_hat**2 * (1 - u_hat**2) - dz[r][v] ** 2, 0.0))
                row.update(d_hat=d_hat, x_hat=rsu_pos[r][0] + s_hat * ex + q_hat * nx,
                           y_hat=rsu_pos[r][1] + s_hat * ey + q_hat * ny)
                q_m = abs(perp[r][v])
                jac = np.array([[u[r][v], d[r][v]],
                                [d[r][v] * (1 - u[r][v] ** 2) / q_m, -d[r][v] ** 2 * u[r][v] / q_m]])
                world = np.array([[ex, nx], [ey, ny]]) @ jac
                row["cov"] = world @ np.diag([row["var_d"], row["var_u"]]) @ world.T
        rows.append(row)

    # MODEL 6: inverse-covariance fusion of the ranged detections of each vehicle.
    est_xy = np.full((n_veh, 2), np.nan)
    est_cov = np.full((n_veh, 2, 2), np.nan)
    est_valid = np.zeros(n_veh, dtype=bool)
    for v in range(n_veh):
        detections = [rows[p] for p, (_, w) in enumerate(pairs) if w == v and rows[p]["cov"] is not None]
        if not detections:
            continue
        origin = np.array([detections[0]["x_hat"], detections[0]["y_hat"]])
        info = np.zeros((2, 2))
        eta = np.zeros(2)
        for row in detections:
            lam_p = np.linalg.inv(np.array(row["cov"]))
            info += lam_p
            eta += lam_p @ (np.array([row["x_hat"], row["y_hat"]]) - origin)
        est_cov[v] = np.linalg.inv(info)
        est_xy[v] = origin + est_cov[v] @ eta
        est_valid[v] = True

    def column(name: str, dtype: type = np.float64) -> np.ndarray:
        return np.array([row[name] for row in rows], dtype=dtype)

    n_rus_arr = column("n_ru", np.int64)
    return RadioOutcome(
        d_m=np.array(d), u=np.array(u), v_r_mps=np.array(vr), sinr=sinr, rate_bps=rate,
        coherent=bool(beams.coherent), pair_rsu=np.array([r for r, _ in pairs], dtype=np.int64),
        pair_veh=np.array([v for _, v in pairs], dtype=np.int64), n_ru=n_rus_arr,
        G=n_rus_arr * q_tones * config.n_symbols, beam_gain_w=column("gain"), snr_echo_tot=column("snr"),
        brms2_hz2=column("brms2"),
        crb_u=column("crb_u"), crb_theta_rad2=column("crb_th"), crb_d_m2=column("crb_d"),
        crb_vr_m2ps2=column("crb_v"), detected=column("detected", bool), var_u=column("var_u"),
        var_theta_rad2=column("var_th"), var_d_m2=column("var_d"), var_vr_m2ps2=column("var_v"),
        d_hat_m=column("d_hat"), u_hat=column("u_hat"), theta_hat_rad=column("th_hat"), vr_hat_mps=column("v_hat"),
        xy_hat_m=np.stack([column("x_hat"), column("y_hat")], axis=-1).reshape(n_pairs, 2), est_xy_m=est_xy,
        est_cov_xy_m2=est_cov, est_valid=est_valid)
