"""slot_sinr (the first passes of the two-pass procedures) and the scheduler's RU bit masks (issue 22)."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.radio.allocation import _mask_rus, _pick
from isac_cosim.radio.beams import angle_mrt
from isac_cosim.radio.slot import evaluate_slot, slot_sinr
from radio_scenarios import noma_scenario, random_overlay, road_scenario


def _same_sinr_and_stream(geometry, beams, alloc, config, overlay=None, noma=None) -> None:
    full_rng, sinr_rng = np.random.default_rng(7), np.random.default_rng(7)
    full = evaluate_slot(geometry, beams, alloc, config, full_rng, overlay=overlay, noma=noma)
    sinr = slot_sinr(geometry, beams, alloc, config, sinr_rng, overlay=overlay, noma=noma)
    np.testing.assert_array_equal(sinr, full.sinr)
    assert full_rng.bit_generator.state == sinr_rng.bit_generator.state


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_slot_sinr_is_evaluate_slots_sinr_and_draws_the_same_noise(seed: int) -> None:
    sc = road_scenario(seed)
    _same_sinr_and_stream(sc.geometry, angle_mrt(sc.steer_u), sc.allocation, sc.config)
    overlay = random_overlay(sc, seed, 6)
    _same_sinr_and_stream(sc.geometry, angle_mrt(sc.steer_u), sc.allocation, sc.config, overlay=overlay)
    ns = noma_scenario(seed)
    _same_sinr_and_stream(ns.scenario.geometry, angle_mrt(ns.steer_u), ns.allocation, ns.scenario.config,
                          noma=ns.pairs)


def _plain_pick(free: list[int], n: int, pattern: str) -> list[int]:
    """The RUs the scheduler takes from the sorted free RUs ``free`` (the former array formulation)."""
    cand = np.asarray(free, dtype=np.int64)
    n = min(n, cand.size)
    if n <= 0:
        return []
    if pattern == "comb":
        return cand[((np.arange(n) + 0.5) * cand.size / n).astype(np.int64)].tolist()
    return cand[:n].tolist()


@pytest.mark.parametrize("pattern", ["contiguous", "comb"])
def test_bit_mask_pick_matches_the_array_formulation(pattern: str) -> None:
    rng = np.random.default_rng(3)
    for _ in range(300):
        n_ru = int(rng.integers(1, 80))
        free = sorted(rng.choice(n_ru, int(rng.integers(0, n_ru + 1)), replace=False).tolist())
        mask = sum(1 << k for k in free)
        want = int(rng.integers(0, n_ru + 2))
        taken = _pick(mask, want, pattern)
        assert [k for k in range(n_ru) if taken >> k & 1] == _plain_pick(free, want, pattern)
    sizes, rus = _mask_rus([0b1011, 0, 1 << 70], 71)
    assert sizes.tolist() == [3, 0, 1] and rus.tolist() == [0, 1, 3, 70]
