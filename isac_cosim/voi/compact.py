"""Selection ŝ_v = {c : VoI(c → v) ≥ DL_th} and the compact augmented state (MODEL 8 "Selection")."""

from __future__ import annotations

import numpy as np


def select_by_threshold(bits: np.ndarray, threshold_bits: float | np.ndarray) -> np.ndarray:
    """ŝ_v membership: VoI ≥ DL_th (MODEL 8). NaN scores (no estimate) are never selected.

    Parameters: ``bits`` (...,) VoI [bit]; ``threshold_bits`` DL_th [bit], broadcastable to ``bits`` (a scalar,
    or e.g. (N, 1) per CAV when DL_th is an agent's action).
    Returns: bool array of the broadcast shape.
    """
    with np.errstate(invalid="ignore"):
        return np.asarray(bits, dtype=np.float64) >= np.asarray(threshold_bits, dtype=np.float64)


def compact_state(scores: np.ndarray, features: np.ndarray, selected: np.ndarray,
                  n_slots: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The compact augmented state of N CAVs: selected candidates by VoI, descending, in n_slots (MODEL 8).

    Parameters
    ----------
    scores : (N, C) float — VoI(c → v) [bit] of candidate column c for CAV row v (NaN: no estimate).
    features : (N, C, d) float — the item each candidate would contribute to the state.
    selected : (N, C) bool — ŝ_v (candidates with a NaN score are treated as unselected).
    n_slots : slots of the state (``VoIConfig.n_slots``); extra selected candidates are dropped, missing ones
        padded.

    Returns
    -------
    state : (N, n_slots, d) float64 — features of the placed candidates, zeros in empty slots.
    mask : (N, n_slots) bool — True where a slot holds a candidate (filled slots come first).
    order : (N, n_slots) int64 — candidate column in each slot, −1 when empty.

    Ties in VoI keep the lower column first.
    """
    scores = np.asarray(scores, dtype=np.float64)
    features = np.asarray(features, dtype=np.float64)
    selected = np.asarray(selected, dtype=bool)
    if scores.ndim != 2 or selected.shape != scores.shape or features.shape[:2] != scores.shape:
        raise ValueError(f"compact_state: need scores (N, C), selected (N, C), features (N, C, d); got "
                         f"{scores.shape}, {selected.shape}, {features.shape}")
    n_cavs, n_cands = scores.shape
    placed = selected & ~np.isnan(scores)
    key = np.where(placed, -scores, np.inf)
    ranked = np.argsort(key, axis=1, kind="stable")[:, :n_slots]
    in_slot = np.take_along_axis(placed, ranked, axis=1)
    width = ranked.shape[1]
    order = np.full((n_cavs, n_slots), -1, dtype=np.int64)
    order[:, :width] = np.where(in_slot, ranked, -1)
    mask = order >= 0
    state = np.zeros((n_cavs, n_slots, features.shape[2]))
    gathered = np.take_along_axis(features, ranked[:, :, None], axis=1)
    state[:, :width] = np.where(in_slot[:, :, None], gathered, 0.0)
    return state, mask, order
