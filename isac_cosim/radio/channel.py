"""Free-space LoS channel and the RU frequency plan (MODEL 3, 4).

On RU k the downlink channel from RSU r to vehicle v is h_rvᵏ = α_rvᵏ · ā(u_rv) with
α_rvᵏ = λ/(4π d_rv) · e^{+j2π f_k d_rv / c} (MODEL 4): a carrier-wavelength amplitude and a per-RU phase. The
phase is formed in float64 as 2π·frac(f_k d / c), i.e. reduced mod 2π, before any complex arithmetic, so a later
cast to complex64 loses nothing that matters.
"""

from __future__ import annotations

import functools

import numpy as np

from isac_cosim.config import SPEED_OF_LIGHT_MPS, RadioConfig
from isac_cosim.radio.array import steering_vector


def ru_offsets_hz(config: RadioConfig) -> np.ndarray:
    """RU centre offsets f_k − f_c = (k − (K−1)/2)·w, shape (K,), float64, read-only (MODEL 3).

    Computed once per numerology (every slot asks for it)."""
    return _ru_offsets_hz(config.n_resource_units, config.ru_bandwidth_hz)


@functools.lru_cache(maxsize=16)
def _ru_offsets_hz(n_resource_units: int, ru_bandwidth_hz: float) -> np.ndarray:
    k = np.arange(n_resource_units, dtype=np.float64)
    offsets = (k - 0.5 * (n_resource_units - 1)) * ru_bandwidth_hz
    offsets.flags.writeable = False
    return offsets


def tone_offsets_hz(config: RadioConfig, ru: int) -> np.ndarray:
    """Offsets from f_c of the Q tones of RU ``ru``, shape (Q,), float64 (MODEL 3)."""
    q = np.arange(config.tones_per_ru, dtype=np.float64)
    n = ru * config.tones_per_ru + q
    return (n - 0.5 * (config.n_tones - 1)) * config.tone_spacing_hz


def path_amplitude(d_m: np.ndarray | float, wavelength_m: float) -> np.ndarray:
    """|α| = λ/(4π d), the free-space amplitude gain; shape of d_m, float64 (MODEL 4)."""
    return wavelength_m / (4.0 * np.pi * np.asarray(d_m, dtype=np.float64))


def path_gain_db(d_m: np.ndarray, wavelength_m: float) -> np.ndarray:
    """20·log10(λ/(4π d)) [dB]; −121.4 dB at 1 km and 28 GHz."""
    return 20.0 * np.log10(path_amplitude(d_m, wavelength_m))


def los_phase_rad(freq_hz: np.ndarray | float, d_m: np.ndarray | float) -> np.ndarray:
    """2π f d / c reduced to [0, 2π), float64; shapes broadcast (MODEL 4)."""
    cycles = np.asarray(freq_hz, dtype=np.float64) * np.asarray(d_m, dtype=np.float64) / SPEED_OF_LIGHT_MPS
    return 2.0 * np.pi * (cycles - np.floor(cycles))


def los_gain(freq_hz: np.ndarray | float, d_m: np.ndarray | float, wavelength_m: float) -> np.ndarray:
    """α = λ/(4π d)·e^{+j2π f d/c}, complex128; shapes broadcast (MODEL 4)."""
    return path_amplitude(d_m, wavelength_m) * np.exp(1j * los_phase_rad(freq_hz, d_m))


def los_channel(freq_hz: float, d_m: float, u: float, wavelength_m: float, n_antennas: int) -> np.ndarray:
    """The explicit channel vector h = α ā(u), shape (M,), complex128 (MODEL 4); for references and tests."""
    return los_gain(freq_hz, d_m, wavelength_m) * steering_vector(u, n_antennas)
