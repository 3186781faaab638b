"""Typed, frozen configuration (ARCHITECTURE "config.py"; defaults from MODEL 1, 3, 6, 7, 8).

A :class:`Config` is built from defaults, then a YAML file, then ``section.key=value`` overrides from the
command line. Unknown keys, wrong types and out-of-range values raise :class:`ConfigError` naming the file and
the dotted key, e.g. ``my.yaml: radio.n_antennas: expected a positive integer, got -4``.

Every field carries its check and a one-line help text in ``metadata``; ``describe()`` renders the key
reference that the README shows. Derived quantities (wavelength, RU bandwidth, noise power, ...) are computed
properties, never configured.
"""

from __future__ import annotations

import dataclasses
import math
import re
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from isac_cosim.errors import ConfigError

SPEED_OF_LIGHT_MPS = 299_792_458.0
BOLTZMANN_J_PER_K = 1.380649e-23
REFERENCE_TEMPERATURE_K = 290.0


# --------------------------------------------------------------------------------------------- checks
def _positive(v: Any) -> bool:
    return v > 0


def _non_negative(v: Any) -> bool:
    return v >= 0


def _unit_interval(v: Any) -> bool:
    return 0.0 <= v <= 1.0


def _open_unit_interval(v: Any) -> bool:
    return 0.0 < v < 1.0


def _choice(*options: str) -> Callable[[Any], bool]:
    def check(v: Any) -> bool:
        return v in options

    check.options = options  # type: ignore[attr-defined]
    return check


def _knob(default: Any, help: str, check: Callable[[Any], bool] | None = None, expect: str = "") -> Any:
    """A config field with its validation rule and documentation."""
    meta = {"help": help, "check": check, "expect": expect}
    if isinstance(default, (list, dict, tuple)) and not isinstance(default, tuple):
        return field(default_factory=lambda: default, metadata=meta)
    return field(default=default, metadata=meta)


def _pos(default: Any, help: str) -> Any:
    kind = "integer" if isinstance(default, int) and not isinstance(default, bool) else "number"
    return _knob(default, help, _positive, f"a positive {kind}")


def _nonneg(default: Any, help: str) -> Any:
    kind = "integer" if isinstance(default, int) and not isinstance(default, bool) else "number"
    return _knob(default, help, _non_negative, f"a non-negative {kind}")


def _one_of(default: str, help: str, *options: str) -> Any:
    return _knob(default, help, _choice(*options), "one of " + ", ".join(repr(o) for o in options))


# --------------------------------------------------------------------------------------------- sections
@dataclass(frozen=True)
class TimeConfig:
    """MODEL 1: long-term slot Δ (SUMO step), T short-term slots of δ = Δ/T each."""

    long_slot_s: float | None = _knob(
        None, "long-term slot Δ [s]; null = the .sumocfg step length (SUMO default 0.1 s)", _positive,
        "a positive number or null")
    short_slots: int = _pos(10, "T, short-term slots per long-term slot (δ = Δ/T)")
    duration_s: float | None = _knob(
        None, "simulated seconds to run after warm-up; null = until the .sumocfg end (or the demand empties)",
        _positive, "a positive number or null")
    warmup_s: float = _nonneg(0.0, "simulated seconds SUMO runs alone before the measured run (fills the network)")


@dataclass(frozen=True)
class RsuConfig:
    """One RSU placed explicitly (``traffic.rsu_mode: yaml``)."""

    x_m: float = _knob(0.0, "x of the array's element 0 in network coordinates [m]")
    y_m: float = _knob(0.0, "y of the array's element 0 in network coordinates [m]")
    axis_deg: float = _knob(0.0, "direction of the ULA axis, counter-clockwise from +x [deg]")
    height_m: float = _pos(15.0, "mast height [m]")


@dataclass(frozen=True)
class DynamicsConfig:
    """MODEL 7: CAV bicycle model with actuation lag and bounds."""

    lag_s: float = _pos(0.02, "actuation lag ξ [s]")
    length_m: float = _pos(4.0, "wheel base / vehicle length D_v of the bicycle model [m]")
    accel_min_mps2: float = _knob(-3.0, "lower bound of u and z [m/s²]", lambda v: v < 0, "a negative number")
    accel_max_mps2: float = _pos(5.0, "upper bound of u and z [m/s²]")
    speed_max_mps: float = _pos(40.0, "upper bound of the longitudinal speed ϑ cos θ [m/s]")
    steer_max_rad: float = _knob(0.1, "steering bound α_max [rad]", lambda v: 0 < v < math.pi / 2,
                                 "a number in (0, π/2)")
    emergency_accel_mps2: float = _knob(-8.0, "z_emerg, the tyre-limit braking the emergency rule of MODEL 7.4 may "
                                        "command (and nothing else) [m/s²]", lambda v: v < 0, "a negative number")


@dataclass(frozen=True)
class TrafficConfig:
    """SUMO coupling: CAV/HDV roles, RSU placement, actuation (MODEL 7)."""

    role_mode: str = _one_of(
        "auto", "how vehicles are marked CAV or HDV: vType parameter 'isac.role', a vType id pattern, a seeded "
        "random draw, or auto (parameter if any vType has it, else pattern if set, else random)",
        "auto", "param", "pattern", "random")
    cav_share: float = _knob(0.5, "CAV share for the random draw", _unit_interval, "a number in [0, 1]")
    cav_vtype_pattern: str = _knob("", "regular expression on vType ids that marks CAVs (role_mode pattern)")
    rsu_mode: str = _one_of(
        "auto", "RSU placement: from 'rsus' below, from POIs of type 'rsu' in the additional files, or along the "
        "busiest multi-lane edges (auto: POIs if present, else 'rsus' if given, else along the busiest edges)",
        "auto", "yaml", "poi", "busiest")
    rsus: tuple[RsuConfig, ...] = _knob((), "explicit RSUs (list of {x_m, y_m, axis_deg, height_m})")
    rsu_spacing_m: float = _pos(250.0, "spacing of automatically placed RSUs along the road [m]")
    rsu_height_m: float = _pos(15.0, "mast height of POI and automatically placed RSUs [m]")
    rsu_setback_m: float = _nonneg(2.0, "distance of automatic RSUs from the outer road edge [m]")
    rsu_max_count: int = _pos(16, "at most this many automatically placed RSUs")
    lateral_resolution_m: float = _nonneg(
        4.0, "SUMO sublane resolution, which enables lateral CAV actuation (positions stay continuous; one sublane "
        "per lane keeps SUMO's step cost low: 2.7 ms vs 4.4 ms at 0.8 m with 300 vehicles); 0 = keep the "
        ".sumocfg's (no lateral motion unless it enables the sublane model)")
    cav_speed_mode: int = _knob(
        24, "SUMO speed mode for CAVs (bits: 1 safe speed, 2 max accel, 4 max decel, 8 right of way, 16 red lights). "
        "MODEL 7.2: 24 keeps only right of way and red lights, so SUMO executes a CAV's command and never corrects it "
        "from the ground truth (the MODEL 7 bounds are the kinematic model's); 25 adds SUMO's safe-speed check, a "
        "perfect-knowledge brake that hides what information is worth", lambda v: 0 <= v <= 127,
        "an integer in [0, 127]")
    collision_action: str = _one_of("warn", "SUMO --collision.action", "warn", "teleport", "remove", "none")
    car_following: str = _one_of("", "HDV car-following model for vTypes that set none ('' = SUMO default Krauss)",
                                 "", "Krauss", "IDM")
    sumo_args: tuple[str, ...] = _knob((), "extra command-line arguments passed to SUMO")
    dynamics: DynamicsConfig = field(default_factory=DynamicsConfig, metadata={"help": "CAV dynamics (MODEL 7)"})


@dataclass(frozen=True)
class RadioConfig:
    """MODEL 3–6: numerology, power, noise, arrays, beams, sensing thresholds."""

    carrier_hz: float = _pos(28e9, "carrier frequency f_c [Hz]")
    tone_spacing_hz: float = _pos(120e3, "OFDM tone spacing Δf [Hz]")
    n_tones: int = _pos(1024, "OFDM tones N")
    n_resource_units: int = _pos(64, "resource units K (Q = N/K contiguous tones each)")
    n_symbols: int = _pos(14, "symbols per sensing interval N_s")
    n_antennas: int = _pos(32, "ULA elements M = M_t = M_r")
    rsu_power_dbm: float = _knob(23.0, "RSU transmit power over the whole carrier [dBm]")
    noise_figure_db: float = _nonneg(9.0, "receiver noise figure [dB]")
    rcs_m2: float = _pos(10.0, "radar cross-section σ_RCS [m²]")
    bsm_bytes: int = _pos(1000, "size of one delivered item (BSM or sensing report) [bytes]")
    cluster_size: int = _knob(2, "RSUs per serving cluster (1 or 2)", lambda v: v in (1, 2), "1 or 2")
    vehicle_antenna_height_m: float = _nonneg(1.5, "vehicle antenna height [m]")
    detection_snr_db: float = _knob(20.0, "echo SNR below which a target is not detected [dB]")
    floor_angle_deg: float = _nonneg(0.05, "estimation-error floor on θ [deg]")
    floor_range_m: float = _nonneg(0.1, "estimation-error floor on d [m]")
    floor_speed_mps: float = _nonneg(0.1, "estimation-error floor on v_r [m/s]")
    sense_rus: int = _pos(4, "RUs of the sensing-only beam toward a requested HDV")
    comm_rus_max: int = _pos(4, "most RUs a CAV's downlink asks for in one short-term slot")
    beam: str = _one_of("angle_mrt", "beamformer of the heuristic policies", "angle_mrt", "csi_mrt", "zf",
                        "single_rsu")
    scheduler: str = _one_of("round_robin", "RU scheduler", "round_robin", "request_weighted")
    ru_pattern: str = _one_of("contiguous", "which RUs a vehicle gets: a contiguous block, or a comb spread over "
                              "the band (a sensing design knob, MODEL 6)", "contiguous", "comb")

    @property
    def wavelength_m(self) -> float:
        """λ = c/f_c, the carrier wavelength [m] (MODEL 3: 10.71 mm at 28 GHz)."""
        return SPEED_OF_LIGHT_MPS / self.carrier_hz

    @property
    def tones_per_ru(self) -> int:
        """Q = N/K, the contiguous tones of one resource unit (MODEL 3)."""
        return self.n_tones // self.n_resource_units

    @property
    def ru_bandwidth_hz(self) -> float:
        """w = QΔf, the bandwidth of one resource unit [Hz] (MODEL 3)."""
        return self.tones_per_ru * self.tone_spacing_hz

    @property
    def bandwidth_hz(self) -> float:
        """B = NΔf, the carrier bandwidth [Hz] (MODEL 3: 122.88 MHz by default)."""
        return self.n_tones * self.tone_spacing_hz

    @property
    def symbol_s(self) -> float:
        """OFDM symbol with normal cyclic prefix, (1 + 144/2048)/Δf (MODEL 3)."""
        return (1.0 + 144.0 / 2048.0) / self.tone_spacing_hz

    @property
    def rsu_power_w(self) -> float:
        """P_r, the RSU's transmit power over the whole carrier [W] (``rsu_power_dbm``, MODEL 3)."""
        return 10.0 ** ((self.rsu_power_dbm - 30.0) / 10.0)

    @property
    def noise_tone_w(self) -> float:
        """σ²_tone = k_B T0 F Δf (MODEL 3)."""
        noise_factor = 10.0 ** (self.noise_figure_db / 10.0)
        return BOLTZMANN_J_PER_K * REFERENCE_TEMPERATURE_K * noise_factor * self.tone_spacing_hz

    @property
    def noise_ru_w(self) -> float:
        """σ²_RU = k_B T0 F w (MODEL 3)."""
        return self.noise_tone_w * self.tones_per_ru


@dataclass(frozen=True)
class PerceptionConfig:
    """What a CAV knows (MODEL 7.3): on-board sensors, tracks, and the candidates the network offers (MODEL 8)."""

    fov_long_half_deg: float = _knob(10.0, "half-angle of the long-range forward sector about the heading [deg]",
                                     lambda v: 0 < v <= 180, "a number in (0, 180]")
    range_long_m: float = _pos(150.0, "range of the long-range forward sector [m]")
    fov_short_half_deg: float = _knob(50.0, "half-angle of the short-range sector about the heading [deg]",
                                      lambda v: 0 < v <= 180, "a number in (0, 180]")
    range_short_m: float = _pos(40.0, "range of the short-range sector [m]")
    range_side_m: float = _nonneg(0.0, "corner radars (MODEL 7.4a): all around the CAV within this range, seen from "
                                  "its centre [m]; 0 = none (the default until the lane-change controller is the "
                                  "default; issue 21 uses 30)")
    fov_rear_half_deg: float = _knob(15.0, "half-angle of the rear corner radars' sector about the backward heading "
                                     "[deg]", lambda v: 0 < v <= 90, "a number in (0, 90]")
    range_rear_m: float = _nonneg(0.0, "range of the rear sector, seen from the CAV's centre [m]; 0 = none (with "
                                  "range_side_m = 0, the default: no corner radars, the CAV sees nothing behind it; "
                                  "issue 21 uses 80)")
    visible_fraction: float = _knob(0.3, "a target is seen iff at least this share of its angular extent, from the "
                                    "front-bumper centre, is inside the field of view and not covered by nearer "
                                    "vehicles", lambda v: 0 < v <= 1, "a number in (0, 1]")
    sigma_pos_base_m: float = _nonneg(0.2, "on-board relative position noise σ = base + per_m · range, per axis [m]")
    sigma_pos_per_m: float = _nonneg(0.005, "range-proportional part of the on-board position noise [m per m]")
    sigma_speed_mps: float = _nonneg(0.1, "on-board velocity noise σ per axis [m/s]")
    confirm_slots: int = _pos(2, "a target is reported after it has been visible in this many consecutive long-term "
                              "slots (track confirmation)")
    track_timeout_s: float = _pos(1.0, "a CAV's track of a vehicle without an update for this long is dropped [s]")
    track_jerk_psd: float = _pos(2.0, "white-jerk spectral density of every track filter (CA model) along the road "
                                 "[m²/s⁵]")
    track_lateral_jerk_psd: float = _pos(0.1, "... across the road (road-constrained tracking: vehicles drift across "
                                         "lanes slowly; the road direction comes from the map) [m²/s⁵]")
    track_lateral_speed_std_mps: float = _pos(0.5, "prior spread of a new network track's lateral speed [m/s]")
    share_range_m: float = _pos(200.0, "Δq_th: HDVs ahead or alongside within this gap are a CAV's candidates, "
                                "beyond the on-board range [m]")
    candidate_lateral_m: float = _pos(6.0, "candidates lie within this distance of the CAV's axis (its lane and "
                                      "the neighbouring ones) [m]")
    max_age_s: float = _pos(1.0, "network tracks and reports older than this carry no information [s]")


@dataclass(frozen=True)
class VoIConfig:
    """MODEL 8: value of information (plug-in Gaussian conditional MI with a resolution floor)."""

    threshold_bits: float = _nonneg(
        0.125, "DL_th: candidates with VoI ≥ this are selected [bit]. 1/8 bit is the median VoI of the scored "
        "candidates in a paper-scale voi run (urban_4lane high, 60 s, seed 0: 0.127 bit), so about half pass")
    horizon_s: float = _pos(1.0, "H_voi: the targets are the CAV's (e, ẽ) (short term) and its predecessor's (a, "
                            "lateral speed) (long term) this long after the features [s]")
    window: int = _knob(200, "F, most recent samples per (CAV, candidate) pair", lambda v: v >= 8,
                        "an integer ≥ 8")
    floor_gap_m: float = _pos(0.1, "Φ: resolution of the spacing-error target [m]")
    floor_speed_mps: float = _pos(0.1, "Φ: resolution of the velocity-error target [m/s]")
    floor_accel_mps2: float = _pos(0.1, "Φ: resolution of the predecessor-acceleration target [m/s²]")
    floor_lateral_mps: float = _pos(0.05, "Φ: resolution of the predecessor-lateral-speed target [m/s]")
    estimator: str = _one_of("mi", "conditional MI (MODEL 8) or the paper's simplified ratio", "mi", "ratio")
    n_slots: int = _pos(4, "slots of the compact augmented state")
    rescore_every_s: float = _pos(1.0, "VoI estimates are recomputed from the windows this often (samples are "
                                  "added every long-term slot) [s]")
    min_samples: int = _knob(16, "pairs with fewer samples get no estimate and are ranked by the policy's fallback "
                             "rule", lambda v: v >= 4, "an integer ≥ 4")
    target: str = _one_of("spacing", "what the `voi` baseline values a candidate by: 'spacing' (the plug-in MI of the "
                          "CAV's future spacing error, MODEL 8) or 'decision' (what the report would change in the "
                          "CAV's next command, MODEL 8.1)", "spacing", "decision")
    selection: str = _one_of("threshold", "ŝ_v: 'threshold' (VoI ≥ DL_th, the paper's) or 'fill' (descending VoI "
                             "until the slot's request budget is used, DL_th as a floor; MODEL 8)",
                             "threshold", "fill")
    decision_floor_mps2: float = _pos(0.1, "σ_u of the decision VoI ½ log₂(1 + D/σ_u²): the command difference "
                                      "that counts as one half bit (MODEL 8.1) [m/s²]")


@dataclass(frozen=True)
class SafetyConfig:
    """MODEL 7.5: constant time headway, TTC, risk threshold (the truth side; the controller uses d_0 and T_v too)."""

    standstill_gap_m: float = _nonneg(2.0, "d_0 of the desired gap d = d_0 + T_v ϑ [m]")
    time_headway_s: float = _pos(1.0, "T_v of the desired gap [s]")
    react_s: float = _nonneg(1.0, "δ_react of the risk threshold Ξ_th = δ_react + ϑ/|z_min| [s]")
    brake_mps2: float = _pos(3.0, "braking capability |z_min| [m/s²]")


@dataclass(frozen=True)
class ControlConfig:
    """MODEL 7.4: the anticipative controller every heuristic baseline drives with, on the CAV's own knowledge."""

    gain_gap: float = _pos(0.45, "k_e, CTH gain on the spacing error [1/s²]")
    gain_speed: float = _pos(1.0, "k_v, CTH gain on the velocity difference [1/s]")
    gain_accel: float = _nonneg(0.5, "k_a, feed-forward gain on a relevant vehicle's estimated acceleration "
                                "(shrunk by its variance: â = a/(1 + var)) [-]")
    cruise_gain: float = _pos(0.5, "gain toward the free speed when nothing relevant is ahead [1/s]")
    lane_keep_omega_rps: float = _pos(0.5, "natural frequency of the critically damped lane-keeping loop [rad/s]")
    lookahead_vehicles: int = _pos(3, "k, known vehicles ahead in the lane that the CTH law follows (k-th: desired "
                                   "gap k·(d_0 + T_v ϑ) + the lengths in between)")
    cutin_horizon_s: float = _pos(3.0, "H_cut: adjacent-lane vehicles predicted to enter the lane within this time "
                                  "are followed from their predicted entry [s]")
    react_s: float = _nonneg(0.3, "δ_react_cav of the emergency rule: estimated TTC < δ_react_cav + ϑ/|z_emerg| "
                             "brakes at z_emerg [s]")
    lane_change: bool = _knob(False, "route-following lane changes decided by the CAVs on their own knowledge (MODEL "
                              "7.4a, control/lanes.py; SUMO then makes no lane change for a CAV: lane-change mode 0); "
                              "False (the default, as before 2026-12-24) = lane keeping, the route-needed changes left "
                              "to SUMO's strategic model (lane-change mode 1)")
    lane_change_b_safe_mps2: float = _pos(4.0, "b_safe of the MOBIL safety criterion: a lane change is accepted iff "
                                          "the new follower's and the CAV's IDM deceleration stay below it [m/s²]")
    lane_change_idm_accel_mps2: float = _pos(1.5, "IDM maximum acceleration a of the gap check's deceleration "
                                             "estimate [m/s²]")
    lane_change_idm_decel_mps2: float = _pos(2.0, "IDM comfortable deceleration b of the gap check's estimate; also "
                                             "the strongest braking used to fall behind a target gap [m/s²]")
    lane_change_omega_rps: float = _pos(1.0, "natural frequency of the lateral loop during a lane change [rad/s]")
    lane_change_lat_speed_mps: float = _pos(1.5, "bound on the lateral speed of a lane change [m/s]")
    lane_change_urgency_m: float = _pos(200.0, "a route-needed change becomes urgent (the CAV slows behind the target "
                                        "gap) within this distance of where it must be done [m]")
    lane_change_per_change_m: float = _pos(40.0, "road length reserved per lane change still needed [m]")
    lane_end_margin_m: float = _nonneg(5.0, "a CAV in a lane that does not continue its route stops this far before "
                                       "the lane end [m]")
    phantom_speed_factor: float = _pos(1.1, "the unseen road behind the CAV's rear sensors' reach holds a vehicle at "
                                       "this factor × the CAV's allowed speed (the gap check's worst case) [-]")
    junction_yield: bool = _knob(False, "yield at unsignalised junctions by the network's right of way to the foes "
                                 "the CAV knows of, and approach a yielding link slowly (MODEL 7.4b, "
                                 "control/junctions.py); False = SUMO's right of way only")
    junction_time_gap_s: float = _nonneg(2.0, "a known foe that reaches its stop line within the CAV's time to clear "
                                         "the junction plus this gap makes the CAV yield [s]")
    junction_approach_speed_mps: float = _nonneg(5.0, "a CAV approaches a yielding link no faster than it can brake "
                                                 "to this speed at the stop line [m/s]")
    junction_decel_mps2: float = _pos(2.0, "deceleration of that approach bound [m/s²]")
    junction_accel_mps2: float = _pos(1.5, "acceleration assumed for the CAV's time to clear a junction [m/s²]")
    junction_lookahead_m: float = _pos(100.0, "the junction rules apply within this distance of the stop line; foes "
                                       "are looked for this far up their lanes [m]")
    junction_inside_m: float = _nonneg(15.0, "a foe up to this far past its stop line (inside the junction) still "
                                       "counts [m]")
    stop_at_signals: bool = _knob(True, "treat a red (or a yellow the CAV can stop for at |z_min|) traffic light "
                                  "ahead as a stopped vehicle at its stop line (signal phase and timing over V2X, "
                                  "MODEL 7.2)")
    request_budget: int | str = _knob(
        "auto", "sensing requests per CAV per short-term slot, one cap for every ordering (MODEL 8): a positive "
        "integer, or 'auto' (what the RUs carry: each ordering's own rule)",
        lambda v: v == "auto" or (isinstance(v, int) and not isinstance(v, bool) and v > 0),
        "a positive integer or 'auto'")


@dataclass(frozen=True)
class RewardConfig:
    """Reward of the RL environment's CAV agents (MODEL 14.3) and RSU agents (MODEL 14.5); training signal only.

    ``kind: safety`` (default): r = −w_risk·(1 − Ξ/Ξ_th)₊ − w_collision·1[collision] − w_rear·(1 − Ξ_rear/Ξ_th)₊
    − w_efficiency·(1 − ϑ/ϑ_ref)₊, zero in free, safe flow. ``kind: paper``: the paper's utility w_ttc·min(Ξ, cap)/cap
    − w_risk·1[Ξ < Ξ_th] − w_spacing·|e|/d − w_velocity·|ẽ|/10 − collision_penalty·1[collision]. Both are computed
    from the truth after SUMO has executed the long-term action (the state at τ + 1, MODEL 14.1)."""

    kind: str = _one_of("safety", "CAV reward: 'safety' (MODEL 14.3, zero in free safe flow) or 'paper' (eq. U-v)",
                        "safety", "paper")
    w_risk: float = _nonneg(1.0, "weight of the graded risk term (1 − Ξ/Ξ_th)₊ ('safety'), of the risk indicator "
                            "('paper')")
    w_collision: float = _nonneg(50.0, "'safety': penalty on a collision of the CAV in the step (large against "
                                 "w_risk)")
    w_rear: float = _nonneg(0.5, "'safety': weight of the follower's graded risk (1 − Ξ_rear/Ξ_th)₊ (a CAV that "
                            "brakes for nothing endangers the car behind)")
    w_efficiency: float = _nonneg(0.1, "'safety': weight of (1 − ϑ/ϑ_ref)₊, ϑ_ref the lane's speed limit (crawling "
                                  "is not optimal)")
    ttc_cap_s: float = _pos(10.0, "'paper': TTC is clipped to this before entering the reward [s]")
    w_ttc: float = _nonneg(1.0, "'paper': weight of the bounded TTC term")
    w_spacing: float = _nonneg(0.05, "'paper': weight of the normalised spacing error")
    w_velocity: float = _nonneg(0.05, "'paper': weight of the normalised velocity error")
    collision_penalty: float = _nonneg(10.0, "'paper': penalty on a collision")
    w_crb: float = _nonneg(1.0, "RSU: weight of the normalised CRB sum")
    w_rate: float = _nonneg(1.0, "RSU: penalty per violated rate constraint")


CAV_NAVIGATION: tuple[str, ...] = ("control.lane_change=true", "control.junction_yield=true",
                                   "perception.range_side_m=30", "perception.range_rear_m=80")
"""The overrides (``--set`` syntax) that turn on the CAVs' own navigation of issue 21 (MODEL 7.4a/b): route-following
lane changes with the MOBIL gap check, junction yielding and the corner radars that the gap check needs. Off by
default until it is measured on the README's tables (it changes every result on urban_4lane); on any other network,
pass them: ``isac-cosim run NET.sumocfg --set control.lane_change=true --set control.junction_yield=true --set
perception.range_side_m=30 --set perception.range_rear_m=80``."""

@dataclass(frozen=True)
class AgentsConfig:
    """Policies and MADDPG hyper-parameters (paper Table I; the learning problem of MODEL 14)."""

    policy: str = _knob("nearest", "decision policy: a baseline name or ckpt:PATH")
    base_policy: str = _knob("none", "the heuristic baseline a learned policy rides on (MODEL 14.2): its controller "
                             "drives (the CAV action is a residual on it), its requests and radio plan are used "
                             "(the RSU action is a residual on that plan); an untrained policy is this baseline "
                             "exactly", lambda v: isinstance(v, str) and bool(v) and not v.startswith("ckpt:"),
                             "a baseline name (see isac-cosim run --help)")
    n_cav_slots: int | None = _knob(None, "CAV agent slots; null = from the demand", _positive,
                                    "a positive integer or null")
    n_candidates: int = _pos(8, "candidate HDVs per CAV (the candidate features of the observation)")
    request_learner: str = _one_of(
        "none", "the request learner of MODEL 14.4: 'none' (the requests are the base policy's) or 'ddpg' (the "
        "short-term DDPG, γ = 0, on the decision improvement at the next decision): a learned per-candidate residual "
        "on the priority of request_base", "none", "ddpg")
    request_base: str = _one_of(
        "voi_decision", "the base priority the request learner's residual acts on (MODEL 14.4): 'voi_decision' (the "
        "decision VoI of MODEL 8.1) or 'ttc'; its refresh rule and the request budget of MODEL 8 apply",
        "voi_decision", "ttc")
    cav_action: str = _one_of(
        "residual", "meaning of a learned CAV's a₀: 'residual' (MODEL 14.2: u = clip(u_ctrl + Δ), Δ = a₀·Δ⁺ for "
        "a₀ ≥ 0, a₀·Δ⁻ below, the positive part bounded by the shield, the emergency rule overriding) or 'direct' (the "
        "paper's: u and α from the actor alone, affine maps of [−1, 1] onto the MODEL 7 bounds, unshielded; for "
        "comparison only)", "residual", "direct")
    residual_up_mps2: float = _pos(0.5, "Δ⁺, the most a residual action adds to the controller's acceleration "
                                   "[m/s²]")
    residual_down_mps2: float = _pos(1.5, "Δ⁻, the most a residual action takes from the controller's acceleration "
                                     "(the learner may brake more readily than push) [m/s²]")
    steer_residual: bool = _knob(False, "learn a steering residual on lane keeping (off: a₁ is ignored and lane "
                                 "keeping is the controller's)")
    steer_offset_max_m: float = _pos(0.3, "with steer_residual: the residual's steering bound is chosen per CAV so "
                                     "that the steady lateral offset it can hold stays within this [m]")
    shield: bool = _knob(True, "the RSS shield of MODEL 14.2 on the CAV's own knowledge: a positive residual is "
                         "bounded so that every relevant vehicle passes the safe-distance test")
    shield_react_s: float = _pos(0.4, "ρ, the shield's response time (RSS: the CAV accelerates at u for ρ, then "
                                 "brakes at |z_min|; the other brakes at |z_emerg|) [s]")
    shield_sigmas: float = _nonneg(2.0, "the shield tests the estimated gap less this many standard deviations")
    lr_actor: float = _pos(1e-4, "actor learning rate")
    lr_critic: float = _pos(1e-4, "critic learning rate")
    gamma_long: float = _knob(0.95, "discount of the long-term agents", _unit_interval, "a number in [0, 1]")
    gamma_short: float = _knob(0.0, "discount of the short-term agents", _unit_interval, "a number in [0, 1]")
    hidden: tuple[int, ...] = _knob((512, 256), "hidden layer sizes")
    batch_size: int = _pos(256, "minibatch size")
    buffer_long: int = _pos(200_000, "replay buffer, long-term CAV transitions (one per CAV per long-term slot)")
    buffer_rare: int = _pos(50_000, "replay buffer of the rare long-term CAV transitions (a risk, rear-risk or "
                            "collision term below zero, a collision, the emergency rule), kept apart so that they are "
                            "not pushed out")
    rare_fraction: float = _knob(0.25, "share of each long-term CAV minibatch drawn from the rare buffer (when it "
                                 "holds enough; stratified replay)", _unit_interval, "a number in [0, 1]")
    buffer_short: int = _pos(100_000, "replay buffer, short-term transitions (RSU beams)")
    tau: float = _knob(0.01, "soft target update rate", _open_unit_interval, "a number in (0, 1)")
    reward: RewardConfig = field(default_factory=RewardConfig, metadata={"help": "reward weights"})
    critic_neighbours: int = _nonneg(0, "K, the nearest CAVs (by position at the long-term slot) whose observations "
                                     "and actions a CAV critic sees besides its own (cost O(N·K), input size "
                                     "independent of N)")
    target_update: str = _one_of("hard", "target networks of the bootstrapped learners: 'hard' copies every "
                                 "target_update_every updates (the paper's table: 1000), 'soft' moves them by tau "
                                 "every update", "hard", "soft")
    target_update_every: int = _pos(1000, "updates between hard target copies (target_update: hard)")
    noise_kind: str = _one_of("ou", "exploration noise of the CAV action: 'ou' (Ornstein–Uhlenbeck, temporally "
                              "correlated across long-term slots, per agent; applied before the shield) or "
                              "'gaussian' (white)", "ou", "gaussian")
    noise_theta: float = _knob(0.15, "OU mean reversion per long-term slot (correlation time ≈ Δ/θ)",
                               lambda v: 0 < v <= 1, "a number in (0, 1]")
    noise_std_start: float = _nonneg(0.2, "exploration: std of the noise on actions in [−1, 1] at the start "
                                     "(stationary std for 'ou')")
    noise_std_end: float = _nonneg(0.05, "exploration: std after noise_decay_steps (linear decay; ≤ noise_std_start)")
    noise_decay_steps: int = _pos(100_000, "exploration: environment steps of the linear noise decay")
    twin_critics: bool = _knob(False, "learning aid (TD3): two critics, the target takes their minimum "
                               "(bootstrapped learners only)")
    target_noise: float = _nonneg(0.0, "learning aid (TD3 target smoothing): std of the clipped noise on the target "
                                  "actions; 0 = off (bootstrapped learners only)")
    target_noise_clip: float = _pos(0.5, "clip of the target smoothing noise")
    actor_delay: int = _pos(1, "learning aid (TD3 delayed actor updates): one actor update every this many critic "
                            "updates; 1 = every update")
    critic_warmup_updates: int = _nonneg(0, "learning aid: critic-only updates of each learner before its actor "
                                         "starts to learn")
    action_penalty: float = _nonneg(0.0, "learning aid: λ of the penalty λ·mean(z²) on the pre-tanh outputs z of the "
                                    "agent's own action in the actor loss; pulls a residual action towards the "
                                    "controller and keeps the actor out of tanh saturation (0 = off; the original "
                                    "MADDPG used 1e-3)")
    normalize_rewards: bool = _knob(False, "learning aid: divide each learner's rewards by their running standard "
                                    "deviation (from the transitions stored so far)")
    normalize_observations: bool = _knob(False, "learning aid: standardise observations with running means and "
                                         "standard deviations (from the observations collected so far; stored in "
                                         "the checkpoint and applied at evaluation)")


@dataclass(frozen=True)
class TrainConfig:
    """``isac-cosim train``: collection, update schedule, checkpoints (two-time-scale MADDPG, paper Algorithm 1)."""

    workers: int = _pos(1, "environment worker processes (one libsumo each); 1 = in the trainer's process")
    warmup_steps: int = _nonneg(1000, "environment steps (all workers) collected before the first update")
    update_every: int = _pos(10, "iterations (one step of every worker) between update rounds")
    short_updates: int = _nonneg(1, "updates of each short-term learner (RSU beams) per round")
    long_updates: int = _nonneg(2, "updates of the long-term learner (the CAV residual) per round")
    checkpoint_every: int = _pos(10_000, "environment steps (all workers) between checkpoints")
    keep_checkpoints: int = _pos(3, "most recent checkpoints kept on disk")
    save_buffers: bool = _knob(True, "store the replay buffers in checkpoints (needed for a bit-for-bit --resume)")
    buffer_storage: str = _one_of("memory", "replay storage: torch tensors in memory, or memory-mapped files in "
                                  "OUT/buffers (for buffers larger than RAM)", "memory", "memmap")
    log_every: int = _pos(1000, "environment steps (all workers) between rows of the learning curves")
    episode_seed_base: int = _nonneg(100_000, "training episode e of worker w uses seed episode_seed_base + "
                                     "e·workers + w (far from the evaluation seeds 0, 1, …)")


@dataclass(frozen=True)
class RecordingConfig:
    """MCAP logging (ARCHITECTURE recording/)."""

    enabled: bool = _knob(True, "write run.mcap")
    radio: str = _one_of("served", "which RSU–vehicle pairs /radio/slot records", "all", "served", "none")
    radio_decimation: int = _pos(2, "record the radio streams of every n-th short-term slot (2: 50 Hz at T = 10; "
                                 "1: every slot, +10 % log size and ~2 % more run time at paper scale)")
    flush_every_s: float = _pos(1.0, "flush the open chunk every this many simulated seconds")
    segment_s: float | None = _knob(None, "start a new file every this many simulated seconds; null = one file",
                                    _positive, "a positive number or null")


@dataclass(frozen=True)
class Config:
    """The whole configuration of one run."""

    seed: int = _knob(0, "seed of SUMO and of every random draw", _non_negative, "a non-negative integer")
    time: TimeConfig = field(default_factory=TimeConfig, metadata={"help": "time scales"})
    traffic: TrafficConfig = field(default_factory=TrafficConfig, metadata={"help": "SUMO coupling"})
    radio: RadioConfig = field(default_factory=RadioConfig, metadata={"help": "radio layer"})
    perception: PerceptionConfig = field(default_factory=PerceptionConfig, metadata={"help": "CAV perception"})
    voi: VoIConfig = field(default_factory=VoIConfig, metadata={"help": "value of information"})
    safety: SafetyConfig = field(default_factory=SafetyConfig, metadata={"help": "safety metrics"})
    control: ControlConfig = field(default_factory=ControlConfig, metadata={"help": "the heuristic controller"})
    agents: AgentsConfig = field(default_factory=AgentsConfig, metadata={"help": "policies and learning"})
    train: TrainConfig = field(default_factory=TrainConfig, metadata={"help": "MADDPG training (isac-cosim train)"})
    recording: RecordingConfig = field(default_factory=RecordingConfig, metadata={"help": "MCAP logging"})


# --------------------------------------------------------------------------------------------- loading
_SECTION_TYPES: dict[type, dict[str, Any]] = {}
"""The resolved type hints of each configuration section (cached: ``typing.get_type_hints`` is slow)."""


def _hints(cls: type) -> dict[str, Any]:
    if cls not in _SECTION_TYPES:
        _SECTION_TYPES[cls] = typing.get_type_hints(cls)
    return _SECTION_TYPES[cls]


_FLOAT_TEXT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _type_name(tp: Any) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        names = " or ".join(_type_name(a) for a in args)
        return names + " or null" if type(None) in typing.get_args(tp) else names
    if origin is tuple:
        return "a list of " + _type_name(typing.get_args(tp)[0]).removeprefix("a ").removeprefix("an ")
    return {int: "an integer", float: "a number", str: "a string", bool: "true or false"}.get(tp, "a mapping")


def _coerce(value: Any, tp: Any, where: str) -> Any:
    """Convert a YAML value to the annotated type or raise ConfigError naming ``where``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if value is None:
            return None
        if len(args) == 1:
            return _coerce(value, args[0], where)
        for option in args:
            try:
                return _coerce(value, option, where)
            except ConfigError:
                pass
        raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping, got {value!r}")
        return _build(tp, value, where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")
        item = typing.get_args(tp)[0]
        return tuple(_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value))
    if tp is bool:
        if isinstance(value, bool):
            return value
    elif tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
    elif tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        if isinstance(value, str) and _FLOAT_TEXT.fullmatch(value.strip()):
            return float(value)  # YAML 1.1 reads 1e9 (no dot) as a string
    elif tp is str:
        if isinstance(value, str):
            return value
    raise ConfigError(f"{where}: expected {_type_name(tp)}, got {value!r}")


def _build(cls: type, data: dict[str, Any], where: str) -> Any:
    hints = _hints(cls)
    names = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        dotted = f"{where}{key}" if where.endswith(": ") else f"{where}.{key}"
        if key not in names:
            known = ", ".join(names)
            raise ConfigError(f"{dotted}: unknown key (known keys here: {known})")
        f = names[key]
        tp = hints[key]
        coerced = _coerce(value, tp, dotted)
        check = f.metadata.get("check")
        if check is not None and coerced is not None and not _passes(check, coerced):
            expect = f.metadata.get("expect") or "a valid value"
            raise ConfigError(f"{dotted}: expected {expect}, got {value!r}")
        kwargs[key] = coerced
    return cls(**kwargs)


def _passes(check: Callable[[Any], bool], value: Any) -> bool:
    if isinstance(value, tuple):
        return all(check(v) for v in value)
    try:
        return bool(check(value))
    except TypeError:
        return False


def _merge(base: dict[str, Any], extra: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in extra.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _parse_override(text: str) -> tuple[list[str], Any]:
    if "=" not in text:
        raise ConfigError(f"--set {text}: expected section.key=value")
    key, raw = text.split("=", 1)
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return key.strip().split("."), value


def load_config(path: str | Path | None = None, overrides: typing.Sequence[str] = (),
                extra: dict[str, Any] | None = None) -> Config:
    """Build a :class:`Config` from defaults, a YAML file, a dict and ``a.b=value`` overrides (in that order).

    Raises ConfigError naming the file (or ``--set``) and the dotted key.
    """
    data: dict[str, Any] = {}
    label = "config"
    if path is not None:
        p = Path(path)
        label = str(p)
        if not p.is_file():
            raise ConfigError(f"{p}: config file not found")
        try:
            loaded = yaml.safe_load(p.read_text()) or {}
        except (OSError, UnicodeDecodeError) as exc:
            raise ConfigError(f"{p}: cannot read the config file ({exc})") from None
        except yaml.YAMLError as exc:
            mark = getattr(exc, "problem_mark", None)
            at = f" at line {mark.line + 1}" if mark is not None else ""
            raise ConfigError(f"{p}: not valid YAML{at}") from None
        if not isinstance(loaded, dict):
            raise ConfigError(f"{p}: expected a mapping of sections at the top level")
        data = loaded
    cfg = _build(Config, data, f"{label}: ") if data else Config()
    if extra:
        cfg = _build(Config, _merge(to_dict(cfg), extra), "config: ")
    if overrides:
        merged = to_dict(cfg)
        for text in overrides:
            keys, value = _parse_override(text)
            node = {keys[-1]: value}
            for k in reversed(keys[:-1]):
                node = {k: node}
            try:
                merged = _merge(merged, node)
                cfg = _build(Config, merged, "--set: ")
            except ConfigError as exc:
                raise ConfigError(f"--set {str(exc).split(': ', 1)[-1]}") from None
    return cfg


def to_dict(cfg: Any) -> dict[str, Any]:
    """Plain nested dict (tuples as lists), suitable for YAML/JSON."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v)}
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        return v

    return plain(cfg)


def dump_config(cfg: Config, path: str | Path) -> None:
    """Write the resolved configuration as YAML."""
    Path(path).write_text(yaml.safe_dump(to_dict(cfg), sort_keys=False, allow_unicode=True))


def describe(cls: type = Config, prefix: str = "") -> list[tuple[str, str, str]]:
    """(dotted key, default, help) for every leaf key: the reference table in the README."""
    rows: list[tuple[str, str, str]] = []
    hints = _hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}{f.name}"
        tp = hints[f.name]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            rows.extend(describe(tp, key + "."))
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
        shown = yaml.safe_dump(to_dict(default) if isinstance(default, tuple) else default,
                               default_flow_style=True).strip().removesuffix("...").strip()
        rows.append((key, shown, f.metadata.get("help", "")))
    return rows
