"""Half-wavelength ULA: steering vectors, beam gains and the closed Dirichlet forms (MODEL 4).

Conventions (MODEL 4): the unnormalised steering vector is ā(u) = [1, e^{−jπu}, …, e^{−jπ(M−1)u}]ᵀ with the
direction cosine u = cos θ measured from the array axis (MODEL 2); element 0 is the phase reference. For two
steering vectors

    ā(x)ᴴ ā(y) = D_M(x − y),   D_M(t) = Σ_m e^{jπmt} = e^{jπ(M−1)t/2} · sin(Mπt/2) / sin(πt/2),

so every MRT inner product, gain and zero-forcing Gram entry is a closed form in the difference of direction
cosines and no length-M vector is needed in hot paths.
"""

from __future__ import annotations

import numpy as np

_SINGULAR = 1e-12


def steering_vector(u: np.ndarray | float, n_antennas: int) -> np.ndarray:
    """ā(u), shape u.shape + (M,), complex128 (MODEL 4); the phase πmu is formed in float64."""
    u = np.asarray(u, dtype=np.float64)
    m = np.arange(n_antennas, dtype=np.float64)
    return np.exp(-1j * np.pi * u[..., None] * m)


def beam_gain(u: np.ndarray | float, w: np.ndarray) -> np.ndarray:
    """g(u; w) = |ā(u)ᴴ w|² for beams w of shape (..., M); u broadcasts against w's leading shape."""
    a = steering_vector(u, w.shape[-1])
    return np.abs(np.sum(np.conj(a) * w, axis=-1)) ** 2


def dirichlet_ratio(t: np.ndarray, n_antennas: int) -> np.ndarray:
    """sin(Mπt/2) / sin(πt/2) (real, signed), with its limits at t ∈ 2ℤ; shape of t, float64."""
    t = np.asarray(t, dtype=np.float64)
    half = 0.5 * np.pi * t
    den = np.sin(half)
    num = np.sin(n_antennas * half)
    small = np.abs(den) < _SINGULAR
    if small.any():
        limit = n_antennas * np.cos(n_antennas * half) / np.cos(half)
        return np.where(small, limit, num / np.where(small, 1.0, den))
    return num / den


def dirichlet_gain(du: np.ndarray, n_antennas: int) -> np.ndarray:
    """Angle-MRT gain g = sin²(Mπ·du/2) / (M sin²(π·du/2)) of w = ā(u′)/√M at du = u − u′ (MODEL 4).

    g ≤ M, g(0) = M, first null at |du| = 2/M. Shape of du, float64.
    """
    r = dirichlet_ratio(du, n_antennas)
    return r * r / n_antennas


def array_factor(t: np.ndarray, n_antennas: int) -> np.ndarray:
    """D_M(t) = ā(x)ᴴ ā(y) at t = x − y, complex128, shape of t (closed form of the inner product)."""
    t = np.asarray(t, dtype=np.float64)
    return dirichlet_ratio(t, n_antennas) * np.exp(0.5j * np.pi * (n_antennas - 1) * t)
