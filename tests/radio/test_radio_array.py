"""ULA steering vectors, beam gains and the closed Dirichlet forms (MODEL 4, MODEL 10)."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.radio.array import array_factor, beam_gain, dirichlet_gain, dirichlet_ratio, steering_vector


def test_steering_vector_convention() -> None:
    """ā(u) = [1, e^{−jπu}, …, e^{−jπ(M−1)u}]ᵀ, unnormalised (MODEL 4)."""
    a = steering_vector(0.3, 5)
    assert a.shape == (5,)
    np.testing.assert_allclose(a, np.exp(-1j * np.pi * 0.3 * np.arange(5)), rtol=0, atol=1e-15)
    assert np.allclose(np.abs(steering_vector(np.array([[0.1, -0.9]]), 7)), 1.0)


@pytest.mark.parametrize("m", [4, 16, 32, 33])
def test_matched_gain_is_m(m: int) -> None:
    """A beam w = ā(u)/√M steered at the target's own u has gain exactly M, for any u."""
    u = np.linspace(-1, 1, 41)
    w = steering_vector(u, m) / np.sqrt(m)
    np.testing.assert_allclose(beam_gain(u, w), m, rtol=1e-12)
    np.testing.assert_allclose(dirichlet_gain(np.zeros(3), m), m, rtol=0)


@pytest.mark.parametrize("m", [8, 32])
def test_first_null_at_two_over_m(m: int) -> None:
    """The main lobe falls monotonically from M at Δu = 0 to its first zero at Δu = 2/M (MODEL 4)."""
    du = np.linspace(0.0, 2.0 / m, 401)
    g = dirichlet_gain(du, m)
    assert g[-1] < 1e-25 * m
    assert np.all(np.diff(g) < 0)
    assert np.all(g[:-1] > 0)
    w = steering_vector(0.2, m) / np.sqrt(m)
    assert beam_gain(0.2 + 2.0 / m, w) < 1e-25 and beam_gain(0.2 - 2.0 / m, w) < 1e-25
    assert beam_gain(0.2 + 3.0 / m, w) > 0.01


def test_dirichlet_closed_form_equals_vector_product() -> None:
    """Closed forms == explicit products: |ā(u)ᴴā(u′)|²/M and ā(x)ᴴā(y) = D_M(x − y), incl. near 0 and ±2."""
    rng = np.random.default_rng(3)
    for m in (2, 5, 16, 32):
        x = rng.uniform(-1, 1, 500)
        y = np.concatenate([rng.uniform(-1, 1, 490), x[:5] + 1e-9, np.full(5, -1.0)])
        x[-5:] = 1.0
        vec = np.sum(np.conj(steering_vector(x, m)) * steering_vector(y, m), axis=-1)
        np.testing.assert_allclose(array_factor(x - y, m), vec, rtol=1e-10, atol=1e-11 * m)
        np.testing.assert_allclose(dirichlet_gain(x - y, m), np.abs(vec) ** 2 / m, rtol=1e-9, atol=1e-12 * m)
        np.testing.assert_allclose(dirichlet_ratio(x - y, m) ** 2, np.abs(vec) ** 2, rtol=1e-9, atol=1e-11 * m)


def test_gain_never_exceeds_m() -> None:
    du = np.random.default_rng(0).uniform(-2, 2, 10_000)
    assert dirichlet_gain(du, 32).max() <= 32 * (1 + 1e-12)
