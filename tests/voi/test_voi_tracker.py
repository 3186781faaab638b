"""VoITracker: samples pair features with the target H calls later, windows, eviction, caching (MODEL 8)."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.config import VoIConfig
from isac_cosim.errors import ConfigError
from isac_cosim.growable import PairIndex
from isac_cosim.voi import VoITracker, estimate_voi

FLOOR = np.array([1e-6, 1e-6])


def key(cav, cand):
    return int(PairIndex.key(np.array([cav]), np.array([cand]))[0])


def test_a_sample_pairs_features_with_the_target_h_calls_later():
    tr = VoITracker(1, 1, 2, floor=FLOOR, window=50, horizon_slots=3, min_samples=4)
    k = np.array([key(1, 2)])
    for t in range(10):
        tr.observe(k, np.array([[t]]), np.array([[10 * t]]), np.array([[100 * t, -t]]))
    own, cand, target = tr.window_samples(k[0])
    np.testing.assert_array_equal(own[:, 0], np.arange(7))
    np.testing.assert_array_equal(cand[:, 0], 10 * np.arange(7))
    np.testing.assert_array_equal(target, np.stack([100 * np.arange(3, 10), -np.arange(3, 10)], axis=1))


def test_a_pair_missing_h_calls_earlier_gets_no_sample_and_chains_are_per_pair():
    tr = VoITracker(0, 1, 1, floor=np.ones(1), window=50, horizon_slots=2, min_samples=3)
    a, b = key(1, 2), key(1, 3)
    seen_b = {0, 1, 3, 4, 5}
    for t in range(6):
        keys = [a] + ([b] if t in seen_b else [])
        tr.observe(np.array(keys), None, np.full((len(keys), 1), float(t)), np.full((len(keys), 1), 10.0 * t))
    _, cand_a, _ = tr.window_samples(a)
    _, cand_b, target_b = tr.window_samples(b)
    np.testing.assert_array_equal(cand_a[:, 0], [0, 1, 2, 3])
    np.testing.assert_array_equal(cand_b[:, 0], [1, 3], "t = 3 closes t = 1; t = 5 closes t = 3; t = 4 has no t = 2")
    np.testing.assert_array_equal(target_b[:, 0], [30.0, 50.0])


def test_non_finite_samples_are_not_stored_and_the_window_rolls():
    tr = VoITracker(0, 1, 1, floor=np.ones(1), window=4, horizon_slots=1, min_samples=3)
    k = np.array([key(0, 1)])
    for t in range(8):
        tr.observe(k, None, np.array([[np.nan if t == 2 else float(t)]]), np.array([[float(t)]]))
    _, cand, _ = tr.window_samples(k[0])
    np.testing.assert_array_equal(cand[:, 0], [3, 4, 5, 6], "t = 2's NaN dropped; only the 4 newest kept")


def test_eviction_and_forgetting_end_a_chain_and_a_new_chain_starts_empty():
    tr = VoITracker(0, 1, 1, floor=np.ones(1), window=10, horizon_slots=1, min_samples=3, evict_after=3)
    a, b = key(5, 6), key(7, 6)
    for t in range(4):
        tr.observe(np.array([a, b]), None, np.ones((2, 1)) * t, np.ones((2, 1)) * t)
    assert len(tr) == 2
    tr.forget_vehicles(np.array([7]))
    assert len(tr) == 1 and tr.window_samples(b)[1].size == 0
    for _ in range(4):
        tr.observe(np.zeros(0, np.int64), None, np.zeros((0, 1)), np.zeros((0, 1)))
    assert len(tr) == 0, "not observed for evict_after calls"
    tr.observe(np.array([a]), None, np.ones((1, 1)), np.ones((1, 1)))
    assert tr.window_samples(a)[1].size == 0, "a new chain starts without the old samples"


def test_scores_need_min_samples_cache_and_match_the_estimator(informative):
    target, own, cand = informative.sample(np.random.default_rng(2), 1, 400)
    tr = VoITracker(3, 2, 2, floor=FLOOR, window=300, horizon_slots=1, min_samples=20)
    k = np.array([key(1, 9)])
    bits, stderr, n = tr.scores(k)
    assert np.isnan(bits[0]) and n[0] == 0
    for t in range(400):
        # the target passed at t completes the features of t − 1: feed y(t − 1 + 1) = target row t − 1 shifted
        y = target[0, t - 1] if t else np.full(2, np.nan)
        tr.observe(k, own[0, t][None], cand[0, t][None], y[None])
    bits, stderr, n = tr.scores(k)
    assert n[0] == 300
    own_w, cand_w, y_w = tr.window_samples(k[0])
    expect, expect_se = estimate_voi(y_w, own_w, cand_w, floor=FLOOR)
    assert bits[0] == pytest.approx(expect) and stderr[0] == pytest.approx(expect_se)
    assert bits[0] == pytest.approx(informative.mutual_information_bits(), rel=0.15)
    again, _, _ = tr.scores(k, refresh=False)
    assert again[0] == bits[0]


def test_unknown_pairs_and_bad_shapes():
    tr = VoITracker(1, 1, 1, floor=np.ones(1), horizon_slots=1)
    bits, _, n = tr.scores(np.array([key(3, 4)]))
    assert np.isnan(bits[0]) and n[0] == 0
    with pytest.raises(ValueError, match="cand"):
        tr.observe(np.array([1]), np.zeros((1, 1)), np.zeros((1, 2)), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="twice"):
        tr.observe(np.array([1, 1]), np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1)))


def test_config_errors_name_the_section():
    with pytest.raises(ConfigError, match="voi"):
        VoITracker.from_config(VoIConfig(), 1, 1, 2, floor=np.array([0.1]), horizon_slots=10)


def _plain_observe(rows, own, cand, target_now, call, slot, horizon, window, pending, pending_call, data, count,
                   last_call):
    """The plain NumPy reference of ``tracker._observe_kernel`` (same arguments, same effect on the tables)."""
    closes = pending_call[rows, slot] == call - horizon
    if closes.any():
        r = rows[closes]
        sample = np.concatenate([pending[r, slot], target_now[closes]], axis=1)
        ok = np.isfinite(sample).all(axis=1)
        r, sample = r[ok], sample[ok]
        data[r, count[r] % window] = sample
        count[r] += 1
    pending[rows, slot] = np.concatenate([own, cand], axis=1)
    pending_call[rows, slot] = call
    last_call[rows] = call


def test_the_observe_kernel_equals_its_plain_reference(monkeypatch):
    """Two trackers fed the same random calls (pairs coming and going, non-finite entries, rows recycled), one
    through the compiled kernel and one through the plain NumPy reference, hold the same tables and scores."""
    from isac_cosim.voi import tracker as tracker_module

    rng = np.random.default_rng(3)
    kernel = VoITracker(2, 3, 2, floor=FLOOR, window=20, horizon_slots=3, min_samples=8, evict_after=5, capacity=4)
    plain = VoITracker(2, 3, 2, floor=FLOOR, window=20, horizon_slots=3, min_samples=8, evict_after=5, capacity=4)
    for step in range(60):
        pairs = np.unique(np.concatenate([PairIndex.key(np.arange(10, 14), np.arange(20, 24)),
                                          PairIndex.key(rng.integers(0, 4, 12), rng.integers(0, 6, 12))]))
        own, cand, target = rng.normal(size=(pairs.size, 2)), rng.normal(size=(pairs.size, 3)), rng.normal(
            size=(pairs.size, 2))
        cand[rng.random(cand.shape) < 0.05] = np.nan
        kernel.observe(pairs, own, cand, target)
        with monkeypatch.context() as m:
            m.setattr(tracker_module, "_observe_kernel", _plain_observe)
            plain.observe(pairs, own, cand, target)
        if step % 7 == 6:
            for tr in (kernel, plain):
                tr.forget_vehicles(np.array([step % 4]))
    for name in ("data", "count", "pending", "pending_call", "last_call"):
        np.testing.assert_array_equal(getattr(kernel.rows, name), getattr(plain.rows, name))
    keys = kernel.pairs.keys
    np.testing.assert_array_equal(keys, plain.pairs.keys)
    assert np.isfinite(kernel.scores(keys)[0]).any()
    np.testing.assert_array_equal(kernel.scores(keys)[0], plain.scores(keys)[0])
