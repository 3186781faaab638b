"""Downlink SINR, rate and delivery under OFDMA cell-free joint transmission (MODEL 5).

Coherent joint transmission (phase-aligned beams):

    Γ_vᵏ = |Σ_{r∈𝓡_v} h_rvᵏᴴ f_rk|² / ( Σ_{v′≠v, ρ_{v′}ᵏ=1} |Σ_{r∈𝓡_{v′}} h_rvᵏᴴ f_rk|² + σ²_RU )

with the victim's own channel h_rv in the interference. Non-coherent (angle-MRT, no phase): the numerator is
Σ_r |h_rvᴴ f_rk|² and the interference Σ_{v′} Σ_{r∈𝓡_{v′}} |h_rvᴴ f_rk|². Only RSUs that reuse RU k for other
vehicles interfere, so the work is O(K · R · victims per RU).
"""

from __future__ import annotations

import numpy as np

from isac_cosim.radio.allocation import StreamTable


def entry_sinr(table: StreamTable, amplitude: np.ndarray | None, power: np.ndarray, noise_ru_w: float
               ) -> np.ndarray:
    """Γ for every active (vehicle, RU) entry, (A,) float64 (MODEL 5).

    amplitude (A, R) complex h_rvᵏᴴ f_rk for coherent combining, or None for non-coherent; power (A, R) = |·|².
    """
    signal, interference = entry_signal_interference(table, amplitude, power)
    return signal / (interference + noise_ru_w)


def entry_signal_interference(table: StreamTable, amplitude: np.ndarray | None, power: np.ndarray,
                              own_slot: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(signal, interference) received at every active entry, each (A,) float64 [W] (MODEL 5, 12).

    own_slot (A,) int64: the slot of the stream that carries entry a's data, default ``table.slot`` (its own).
    A NOMA near user's data rides on its far partner's beam (MODEL 12 dou_lite), so its own_slot is the far
    user's slot; the signal is then the pair beam's power at the entry and everything else is interference.
    """
    own = table.slot if own_slot is None else own_slot
    mine = table.entry_owner == own[:, None]
    if amplitude is None:
        signal = (power * mine).sum(axis=1)
        interference = (power * ~mine).sum(axis=1)
    else:
        onehot = table.entry_owner[:, :, None] == np.arange(table.n_slots)
        per_stream = np.einsum("ar,arj->aj", amplitude, onehot)
        p = per_stream.real**2 + per_stream.imag**2
        own_col = np.arange(table.n_slots) == own[:, None]
        signal = (p * own_col).sum(axis=1)
        interference = (p * ~own_col).sum(axis=1)
    return signal, interference


def rate_bps(veh: np.ndarray, sinr: np.ndarray, ru_bandwidth_hz: float, n_vehicles: int) -> np.ndarray:
    """R_v = Σ_k ρ_vᵏ · w · log₂(1 + Γ_vᵏ) [bit/s] (MODEL 5); veh, sinr (A,) per entry → (V,) float64."""
    rate = np.bincount(veh, weights=ru_bandwidth_hz * np.log2(1.0 + sinr), minlength=n_vehicles)
    return rate.astype(np.float64, copy=False)


def slot_bits(rate_bps_: np.ndarray, slot_s: float) -> np.ndarray:
    """Bits deliverable in one short-term slot, δ·R_v (MODEL 5)."""
    return np.asarray(rate_bps_, dtype=np.float64) * slot_s


def deliverable_items(rate_bps_: np.ndarray, slot_s: float, bsm_bytes: int = 1000) -> np.ndarray:
    """The largest n with δ·R_v ≥ 8·bsm_bytes·n, (V,) int64 (MODEL 5); consistent with :func:`delivers`."""
    bits = slot_bits(rate_bps_, slot_s)
    item = 8.0 * bsm_bytes
    n = np.floor(bits / item).astype(np.int64)
    n -= bits < item * n
    n += bits >= item * (n + 1)
    return np.maximum(n, 0)


def delivers(rate_bps_: np.ndarray, n_items: np.ndarray | int, slot_s: float, bsm_bytes: int = 1000) -> np.ndarray:
    """Delivery test δ·R_v ≥ 8·bsm_bytes·n (the rate constraint C̄_v; MODEL 5), bool of the broadcast shape."""
    return slot_bits(rate_bps_, slot_s) >= 8.0 * bsm_bytes * np.asarray(n_items)
