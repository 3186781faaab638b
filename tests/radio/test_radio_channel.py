"""Free-space LoS channel, phases and the RU frequency plan (MODEL 3, 4, MODEL 10)."""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from isac_cosim.config import SPEED_OF_LIGHT_MPS, RadioConfig
from isac_cosim.radio.channel import (
    los_channel,
    los_gain,
    los_phase_rad,
    path_amplitude,
    path_gain_db,
    ru_offsets_hz,
    tone_offsets_hz,
)


def test_free_space_path_gain_1km_28ghz() -> None:
    """20·log10(λ/(4πd)) at d = 1 km, f = 28 GHz: λ = 10.707 mm, 4πd = 12566 m → −121.39 dB (MODEL 10)."""
    lam = RadioConfig().wavelength_m
    assert abs(lam - 0.0107069) < 1e-7
    gain = float(path_gain_db(1000.0, lam))
    assert abs(gain - (-121.39)) < 0.01
    assert abs(gain - 20 * math.log10(SPEED_OF_LIGHT_MPS / 28e9 / (4 * math.pi * 1000.0))) < 1e-12
    assert float(path_gain_db(2000.0, lam)) - gain == pytest.approx(-20 * math.log10(2), abs=1e-12)


def test_phase_reduced_mod_2pi_in_float64() -> None:
    """2π f d / c is reduced mod 2π in float64; the reduced phase matches exact rational arithmetic (MODEL 4)."""
    f, d = 28e9 + 61.38e6, 987.654321
    exact_cycles = Fraction(f) * Fraction(d) / Fraction(SPEED_OF_LIGHT_MPS)
    frac = float(exact_cycles - math.floor(exact_cycles))
    phase = float(los_phase_rad(f, d))
    assert 0.0 <= phase < 2 * np.pi
    assert abs(phase - 2 * math.pi * frac) < 1e-6
    alpha64 = np.complex64(los_gain(f, d, RadioConfig().wavelength_m))
    exact = path_amplitude(d, RadioConfig().wavelength_m) * np.exp(2j * np.pi * frac)
    assert abs(alpha64 - exact) / abs(exact) < 1e-6


def test_channel_vector_is_alpha_times_steering() -> None:
    cfg = RadioConfig()
    h = los_channel(28e9, 100.0, 0.5, cfg.wavelength_m, 8)
    assert h.shape == (8,)
    np.testing.assert_allclose(np.abs(h), cfg.wavelength_m / (4 * np.pi * 100.0), rtol=1e-14)
    np.testing.assert_allclose(h[1] / h[0], np.exp(-1j * np.pi * 0.5), rtol=1e-12)


def test_ru_plan_tiles_the_band() -> None:
    """RU k holds Q contiguous tones centred on f_k = f_c + (k − (K−1)/2)·w; the RUs tile all N tones (MODEL 3)."""
    cfg = RadioConfig(n_resource_units=8)
    centres = ru_offsets_hz(cfg)
    tones = np.concatenate([tone_offsets_hz(cfg, k) for k in range(8)])
    np.testing.assert_allclose(np.diff(tones), cfg.tone_spacing_hz)
    assert tones.size == cfg.n_tones
    np.testing.assert_allclose(tones.mean(), 0.0, atol=1e-6)
    for k in range(8):
        np.testing.assert_allclose(tone_offsets_hz(cfg, k).mean(), centres[k], rtol=1e-12)
    np.testing.assert_allclose(np.diff(centres), cfg.ru_bandwidth_hz)
