"""Selection by threshold and the compact augmented state (MODEL 8 "Selection")."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.voi import compact_state, select_by_threshold


def _brute_force(scores, features, selected, n_slots):
    n_cavs, n_cands, dim = features.shape
    state = np.zeros((n_cavs, n_slots, dim))
    mask = np.zeros((n_cavs, n_slots), dtype=bool)
    order = np.full((n_cavs, n_slots), -1)
    for v in range(n_cavs):
        chosen = [c for c in range(n_cands) if selected[v, c] and not np.isnan(scores[v, c])]
        chosen.sort(key=lambda c: (-scores[v, c], c))
        for slot, c in enumerate(chosen[:n_slots]):
            state[v, slot] = features[v, c]
            mask[v, slot] = True
            order[v, slot] = c
    return state, mask, order


@pytest.mark.parametrize("n_slots", [1, 4, 9])
def test_compact_state_matches_a_loop(n_slots):
    rng = np.random.default_rng(n_slots)
    n_cavs, n_cands, dim = 40, 6, 3
    scores = np.round(rng.normal(size=(n_cavs, n_cands)), 1)  # rounding makes ties
    scores[rng.random(scores.shape) < 0.1] = np.nan
    features = rng.normal(size=(n_cavs, n_cands, dim))
    selected = rng.random(scores.shape) < 0.6
    selected[0] = False
    selected[1] = True
    got = compact_state(scores, features, selected, n_slots)
    want = _brute_force(scores, features, selected, n_slots)
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)
    state, mask, order = got
    assert not mask[0].any() and (order[0] == -1).all() and not state[0].any()
    assert (np.diff(mask.astype(int), axis=1) <= 0).all()  # filled slots first


def test_compact_state_orders_by_voi_descending():
    scores = np.array([[0.1, 0.9, 0.5, 0.7]])
    features = np.arange(4.0).reshape(1, 4, 1)
    state, mask, order = compact_state(scores, features, np.array([[True, True, False, True]]), 4)
    np.testing.assert_array_equal(order, [[1, 3, 0, -1]])
    np.testing.assert_array_equal(state[..., 0], [[1.0, 3.0, 0.0, 0.0]])
    np.testing.assert_array_equal(mask, [[True, True, True, False]])


def test_select_by_threshold():
    bits = np.array([0.2, 0.05, 0.049, np.nan, -0.1])
    np.testing.assert_array_equal(select_by_threshold(bits, 0.05), [True, True, False, False, False])
    per_cav = select_by_threshold(np.array([[0.2, 0.3], [0.2, 0.3]]), np.array([[0.25], [0.1]]))
    np.testing.assert_array_equal(per_cav, [[False, True], [True, True]])
