"""VoITracker: sample formation (features t−1, target t), ring buffers, row recycling, cached scores (MODEL 8)."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.config import VoIConfig
from isac_cosim.errors import ConfigError
from isac_cosim.voi import VoITracker, estimate_voi


def _observe_scalar(tracker, pairs, t):
    """Every pair in ``pairs`` observed at call t with own = t + k, cand = 10 t + k, target = 100 t + k."""
    cav = [p[0] for p in pairs]
    cand = [p[1] for p in pairs]
    k = np.array([[float(i)] for i in range(len(pairs))])
    tracker.observe(cav, cand, t + k, 10.0 * t + k, 100.0 * t + k)


def test_sample_pairs_previous_features_with_the_current_target():
    tracker = VoITracker(1, 1, 1, window=10, min_samples=4)
    for t in range(4):
        _observe_scalar(tracker, [("cav0", "hdv0")], t)
    own, cand, target = tracker.window_samples("cav0", "hdv0")
    np.testing.assert_array_equal(own[:, 0], [0, 1, 2])
    np.testing.assert_array_equal(cand[:, 0], [0, 10, 20])
    np.testing.assert_array_equal(target[:, 0], [100, 200, 300])


def test_a_missing_call_breaks_the_chain():
    tracker = VoITracker(1, 1, 1, window=10, min_samples=4)
    a, b = ("cav0", "hdv0"), ("cav0", "hdv1")
    _observe_scalar(tracker, [a, b], 0)
    _observe_scalar(tracker, [a, b], 1)
    _observe_scalar(tracker, [a], 2)  # b absent
    _observe_scalar(tracker, [b, a], 3)
    _observe_scalar(tracker, [a, b], 4)
    own_b, _, target_b = tracker.window_samples(*b)
    # b: (0 → 1) sample, nothing across the gap at 2, then (3 → 4); b has k = 1 at t = 0, 1, 4 and k = 0 at t = 3
    np.testing.assert_array_equal(own_b[:, 0], [0 + 1, 3 + 0])
    np.testing.assert_array_equal(target_b[:, 0], [100 + 1, 400 + 1])
    own_a, _, _ = tracker.window_samples(*a)
    assert own_a.shape[0] == 4


def test_non_finite_values_skip_the_sample_only():
    tracker = VoITracker(1, 1, 1, window=10, min_samples=4)
    pair = (["c"], ["h"])
    tracker.observe(*pair, [[0.0]], [[0.0]], [[0.0]])
    tracker.observe(*pair, [[1.0]], [[1.0]], [[np.nan]])  # target unknown: no sample (0 → 1)
    tracker.observe(*pair, [[2.0]], [[np.inf]], [[2.0]])  # sample (1 → 2) stored; cand(2) unusable
    tracker.observe(*pair, [[3.0]], [[3.0]], [[3.0]])  # (2 → 3) dropped
    tracker.observe(*pair, [[4.0]], [[4.0]], [[4.0]])  # (3 → 4) stored
    own, cand, target = tracker.window_samples("c", "h")
    np.testing.assert_array_equal(np.column_stack([own, cand, target]), [[1, 1, 2], [3, 3, 4]])


def test_ring_buffers_and_scores_match_a_brute_force_history():
    """Random presence over 90 calls with F = 24: each window is the last F samples of the full history
    (built by hand), and the scores equal estimate_voi on that window."""
    rng = np.random.default_rng(7)
    window, dx, dc, dy = 24, 2, 1, 1
    pairs = [(f"cav{i % 3}", f"hdv{i}") for i in range(7)]
    tracker = VoITracker(dx, dc, dy, window=window, min_samples=10, capacity=2)
    history = {p: [] for p in pairs}
    last = {}
    for t in range(90):
        present = [p for p in pairs if rng.random() < 0.85]
        rng.shuffle(present)
        own = rng.normal(size=(len(present), dx))
        cand = own[:, :1] + 0.5 * rng.normal(size=(len(present), dc))
        target = rng.normal(size=(len(present), dy))
        tracker.observe([p[0] for p in present], [p[1] for p in present], own, cand, target)
        for i, p in enumerate(present):
            if p in last and last[p][0] == t - 1:
                history[p].append(np.concatenate([last[p][1], target[i]]))
            last[p] = (t, np.concatenate([own[i], cand[i]]))
    bits, stderr, n_samples = tracker.scores([p[0] for p in pairs], [p[1] for p in pairs])
    for i, p in enumerate(pairs):
        expected = np.array(history[p][-window:])
        got = np.column_stack(tracker.window_samples(*p))
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)
        assert n_samples[i] == len(expected)
        assert len(history[p]) > window  # the ring has wrapped
        want = estimate_voi(expected[:, dx + dc:], expected[:, :dx], expected[:, dx:dx + dc])
        assert (bits[i], stderr[i]) == pytest.approx(want, rel=1e-9, abs=1e-12)


def test_scores_are_nan_below_min_samples_and_for_unknown_pairs():
    tracker = VoITracker(1, 1, 1, window=50, min_samples=12)
    rng = np.random.default_rng(3)
    for _ in range(12):
        tracker.observe(["c"], ["h"], rng.normal(size=(1, 1)), rng.normal(size=(1, 1)), rng.normal(size=(1, 1)))
    bits, stderr, n = tracker.scores(["c", "c", "x"], ["h", "other", "h"])
    assert n.tolist() == [11, 0, 0]
    assert np.isnan(bits).all() and np.isnan(stderr).all()
    tracker.observe(["c"], ["h"], [[0.0]], [[0.0]], [[0.0]])
    bits, _, n = tracker.scores(["c"], ["h"])
    assert n[0] == 12 and np.isfinite(bits[0])


def test_min_samples_is_raised_to_what_the_estimator_needs():
    tracker = VoITracker(4, 4, 2, window=200, min_samples=16)
    assert tracker.min_samples_effective == 22  # the fit half needs d_x + d_c + 3 = 11 samples
    with pytest.raises(ValueError, match="too small"):
        VoITracker(4, 4, 2, window=12)
    with pytest.raises(ConfigError, match="voi.window"):
        VoITracker.from_config(VoIConfig(window=12), 4, 4, 2)


def test_forget_and_eviction_recycle_rows_without_leaking_samples():
    tracker = VoITracker(1, 1, 1, window=16, min_samples=8, evict_after=3, capacity=4)
    for t in range(20):
        _observe_scalar(tracker, [("a", "h0"), ("a", "h1"), ("b", "h0"), ("b", "h2")], t)
    assert tracker.capacity == 4 and len(tracker) == 4
    assert tracker.forget("a") == 2
    assert tracker.forget_candidate("h2") == 1
    assert tracker.pairs() == [("b", "h0")]
    for t in range(20, 23):  # two new pairs reuse the freed rows; ("b","h0") keeps going
        _observe_scalar(tracker, [("b", "h0"), ("c", "h5"), ("a", "h0")], t)
    assert tracker.capacity == 4
    own, _, target = tracker.window_samples("a", "h0")
    np.testing.assert_array_equal(own[:, 0], [20 + 2, 21 + 2])  # a fresh chain, nothing from the old pair
    np.testing.assert_array_equal(target[:, 0], [2100 + 2, 2200 + 2])
    for t in range(23, 26):  # ("c","h5") and ("a","h0") absent for 3 calls → evicted
        _observe_scalar(tracker, [("b", "h0")], t)
    assert tracker.pairs() == [("b", "h0")]
    assert tracker.window_samples("c", "h5")[0].shape == (0, 1)
    assert tracker.window_samples("b", "h0")[0].shape[0] == 16


def test_recycled_rows_score_like_fresh_ones():
    """A row that held a long window before recycling gives the same estimate as a brand-new tracker."""
    rng = np.random.default_rng(11)
    old = VoITracker(2, 2, 1, window=40, min_samples=12, capacity=1)
    for _ in range(60):
        old.observe(["a"], ["h"], rng.normal(size=(1, 2)) * 50, rng.normal(size=(1, 2)) * 50, rng.normal(size=(1, 1)))
    old.forget("a")
    fresh = VoITracker(2, 2, 1, window=40, min_samples=12)
    stream = [(rng.normal(size=(1, 2)), rng.normal(size=(1, 2)), rng.normal(size=(1, 1))) for _ in range(25)]
    for own, cand, target in stream:
        old.observe(["b"], ["h"], own, cand, target)
        fresh.observe(["b"], ["h"], own, cand, target)
    assert old.capacity == 1
    np.testing.assert_allclose(np.concatenate(old.scores(["b"], ["h"])),
                               np.concatenate(fresh.scores(["b"], ["h"])), rtol=1e-12)


def test_scores_are_cached_until_new_samples(monkeypatch):
    rng = np.random.default_rng(5)
    tracker = VoITracker(1, 1, 1, window=30, min_samples=10)
    cav, cand = ["a", "a", "b"], ["h0", "h1", "h0"]
    for _ in range(15):
        tracker.observe(cav, cand, rng.normal(size=(3, 1)), rng.normal(size=(3, 1)), rng.normal(size=(3, 1)))
    estimated = []
    original = tracker._estimate
    monkeypatch.setattr(tracker, "_estimate", lambda rows: (estimated.append(rows.size), original(rows))[1])
    first = tracker.scores(cav, cand)
    again = tracker.scores(list(reversed(cav)), list(reversed(cand)))
    assert estimated == [3]
    np.testing.assert_array_equal(again[0], first[0][::-1])
    tracker.observe(cav[:1], cand[:1], [[0.0]], [[0.0]], [[0.0]])  # one new sample, for ("a", "h0") only
    tracker.scores(cav, cand)
    assert estimated == [3, 1]
    tracker.observe(cav[1:], cand[1:], np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1)))  # chains broken
    tracker.scores(cav, cand)
    assert estimated == [3, 1]


def test_select_applies_the_threshold():
    rng = np.random.default_rng(13)
    tracker = VoITracker(1, 1, 1, window=60, min_samples=10)
    cav, cand = ["a", "a", "a"], ["x", "y", "z"]
    for _ in range(60):
        own = rng.normal(size=(3, 1))
        tracker.observe(cav, cand, own, rng.normal(size=(3, 1)), rng.normal(size=(3, 1)))
    bits, _, _ = tracker.scores(cav + ["a"], cand + ["new"])
    assert np.isnan(bits[3])
    at = bits[1]
    chosen = tracker.select(cav + ["a"], cand + ["new"], at)
    np.testing.assert_array_equal(chosen, np.append(bits[:3] >= at, False))
    assert chosen[1]  # VoI exactly at DL_th is selected
    per_pair = tracker.select(cav, cand, np.array([-np.inf, np.inf, bits[2]]))
    np.testing.assert_array_equal(per_pair, [True, False, True])


def test_tracker_finds_the_informative_candidate_on_a_lagged_stream():
    """y(t) = A x_v(t−1) + B x_c(t−1) + n: the informative candidate exceeds DL_th = 0.05 bit, the
    independent one stays near 0 and is not selected."""
    rng = np.random.default_rng(17)
    tracker = VoITracker(2, 2, 1, window=200)
    own_prev = cand_prev = None
    for _ in range(201):
        own = rng.normal(size=(2, 2))  # rows: the same CAV state in both pairs
        own[1] = own[0]
        cand = rng.normal(size=(2, 2))
        if own_prev is None:
            target = rng.normal(size=(2, 1))
        else:
            y = own_prev[0] @ [0.8, -0.4] + cand_prev[0] @ [0.6, 0.3] + 0.5 * rng.normal()
            target = np.full((2, 1), y)
        tracker.observe(["v", "v"], ["informative", "noise"], own, cand, target)
        own_prev, cand_prev = own, cand
    bits, stderr, n = tracker.scores(["v", "v"], ["informative", "noise"])
    assert n.tolist() == [200, 200]
    assert bits[0] > 0.3
    assert abs(bits[1]) < 3 * stderr[1] + 0.02
    np.testing.assert_array_equal(tracker.select(["v", "v"], ["informative", "noise"], 0.05), [True, False])


def test_observe_rejects_duplicates_and_bad_shapes():
    tracker = VoITracker(1, 1, 1, window=16)
    with pytest.raises(ValueError, match="twice"):
        tracker.observe(["a", "a"], ["h", "h"], np.zeros((2, 1)), np.zeros((2, 1)), np.zeros((2, 1)))
    with pytest.raises(ValueError, match="cand"):
        tracker.observe(["a"], ["h"], np.zeros((1, 1)), np.zeros((1, 2)), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="ids"):
        tracker.scores(["a"], [])


def test_from_config_uses_the_voi_section():
    cfg = VoIConfig(window=64, holdout=0.25, ridge=0.01, estimator="ratio", min_samples=20)
    tracker = VoITracker.from_config(cfg, 2, 3, 2)
    assert (tracker.window, tracker.holdout, tracker.ridge, tracker.method) == (64, 0.25, 0.01, "ratio")
    assert tracker.min_samples_effective == 20


def test_no_own_state():
    rng = np.random.default_rng(19)
    tracker = VoITracker(0, 1, 1, window=100, min_samples=10)
    prev = None
    for _ in range(101):
        cand = rng.normal(size=(1, 1))
        target = prev + 0.3 * rng.normal(size=(1, 1)) if prev is not None else cand
        tracker.observe(["a"], ["h"], None, cand, target)
        prev = cand
    own, cand, target = tracker.window_samples("a", "h")
    assert own.shape == (100, 0)
    bits, stderr, _ = tracker.scores(["a"], ["h"])
    assert bits[0] == pytest.approx(estimate_voi(target, None, cand)[0], rel=1e-12)
    assert bits[0] > 1.0
