"""Sensing mutual information and the sensing schedule of the ``dou_lite`` benchmark (MODEL 12 steps 2–3).

Target t sensed over G_t resource elements with total echo SNR SNR_tot (MODEL 6) carries

    I_t = G_t · log₂(1 + SNR_tot/G_t)   [bit],

and counts as sensed if I_t ≥ I_req. With n RUs of equal per-RU beam gain MODEL 6 scales both G = n·Q·N_s and
SNR_tot = n·SNR₁ (SNR₁: the SNR_tot of one RU), so I(n) = n·Q·N_s·log₂(1 + SNR₁/(Q·N_s)) grows linearly in n
and the number of RUs a target needs is a ceiling. The schedule takes the cheapest targets first, which
maximises the number of targets sensed within an RU budget when costs add.
"""

from __future__ import annotations

import numpy as np


def sensing_mi_bits(snr_tot: np.ndarray, G: np.ndarray | float) -> np.ndarray:
    """I = G·log₂(1 + SNR_tot/G) [bit] (MODEL 12 step 2); 0 where G = 0. Arrays broadcast, float64."""
    g = np.asarray(G, dtype=np.float64)
    snr = np.asarray(snr_tot, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(g > 0, g * np.log1p(snr / np.where(g > 0, g, 1.0)) / np.log(2.0), 0.0)


def rus_needed_for_mi(snr_per_ru: np.ndarray, i_req_bits: np.ndarray | float, max_rus: int, re_per_ru: int
                      ) -> np.ndarray:
    """c_t: the smallest number of RUs n ≤ max_rus with I(n) = sensing_mi_bits(n·SNR₁, n·G₁) ≥ I_req
    (MODEL 12 step 3), G₁ = re_per_ru = Q·N_s resource elements per RU.

    snr_per_ru: (T,) SNR_tot of target t on one RU (MODEL 6, e.g. the outcome's snr_echo_tot / n_ru of a pair);
    i_req_bits: scalar or (T,). Returns (T,) int64: 0 where I_req ≤ 0, −1 where even max_rus RUs fall short.
    """
    snr = np.asarray(snr_per_ru, dtype=np.float64)
    req = np.broadcast_to(np.asarray(i_req_bits, dtype=np.float64), snr.shape)
    g1 = float(re_per_ru)
    per_ru = sensing_mi_bits(snr, g1)
    with np.errstate(divide="ignore", invalid="ignore"):
        guess = np.where(per_ru > 0, np.ceil(req / per_ru), np.inf)
    n = np.minimum(np.where(req > 0, guess, 0.0), max_rus + 1.0).astype(np.int64)

    def mi(k: np.ndarray) -> np.ndarray:
        return sensing_mi_bits(k * snr, k * g1)

    lower = np.maximum(n - 1, 0)
    n = np.where((n > 0) & (mi(lower) >= req), lower, n)
    n = np.where((n > 0) & (n <= max_rus) & (mi(n) < req), n + 1, n)
    return np.where(n <= max_rus, n, -1)


def dou_schedule(cost: np.ndarray, budget: float) -> np.ndarray:
    """Targets to sense (T,) bool: sort the costs c_t ascending and add targets while the budget allows
    (MODEL 12 step 3). Infeasible targets (c < 0 or non-finite) are never selected; ties go to the lower index.

    For additive costs this maximises the number of targets whose total cost fits the budget.
    """
    c = np.asarray(cost, dtype=np.float64)
    ok = (c >= 0) & np.isfinite(c)
    order = np.argsort(np.where(ok, c, np.inf), kind="stable")
    spent = np.cumsum(np.where(ok, c, 0.0)[order])
    selected = np.zeros(c.shape, dtype=bool)
    selected[order] = ok[order] & (spent <= budget)
    return selected
