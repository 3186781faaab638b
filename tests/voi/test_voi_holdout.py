"""The hold-out VoI estimator against closed forms and its own statistics (MODEL 8, MODEL 10)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from isac_cosim.testing.voi_holdout import estimate_voi, estimate_voi_batch, holdout_split


def test_matches_linear_gaussian_closed_form_within_5_percent(informative):
    """MODEL 10: at F = 2000 the estimate matches ½ log₂(det Σ_{y|x_v} / det Σ_{y|x_v,x_c}).

    One window has a relative spread of ≈ 3 % at I ≈ 2.3 bit, so the mean of 8 windows (≈ 1 %) must be
    within 5 %, and every window within 4 of its own standard errors.
    """
    truth = informative.mutual_information_bits()
    target, own, cand = informative.sample(np.random.default_rng(11), 8, 2000)
    bits, stderr = estimate_voi_batch(target, own, cand)
    assert abs(bits.mean() / truth - 1.0) < 0.05
    assert np.all(np.abs(bits - truth) < 4.0 * stderr)
    assert np.all(stderr < 0.05 * truth)


def test_single_window_within_5_percent(informative):
    truth = informative.mutual_information_bits()
    target, own, cand = informative.sample(np.random.default_rng(3), 1, 2000)
    bits, stderr = estimate_voi(target[0], own[0], cand[0])
    assert abs(bits - truth) < max(0.05 * truth, 3.0 * stderr)


def test_independent_candidate_is_zero_and_in_sample_average_is_not(independent):
    """B = 0: the hold-out estimate is ≈ 0 (within 2 standard errors in most windows, unbiased on average),
    while averaging the log-likelihood ratio in-sample is biased upward by ≈ d_y·d_c/(2F ln 2)."""
    assert independent.mutual_information_bits() == pytest.approx(0.0, abs=1e-12)
    target, own, cand = independent.sample(np.random.default_rng(5), 200, 400)
    bits, stderr = estimate_voi_batch(target, own, cand)
    spread_of_mean = bits.std(ddof=1) / math.sqrt(bits.size)
    assert abs(bits.mean()) < 4.0 * spread_of_mean
    assert np.mean(np.abs(bits) <= 2.0 * stderr) > 0.75

    in_sample = np.array([_in_sample_llr_bits(t, o, c) for t, o, c in zip(target, own, cand)])
    expected_bias = 2 * 2 / (2 * 400 * math.log(2.0))
    assert in_sample.mean() > 5.0 * in_sample.std(ddof=1) / math.sqrt(in_sample.size)
    assert in_sample.mean() == pytest.approx(expected_bias, rel=0.25)


def _in_sample_llr_bits(target, own, cand):
    """Plain OLS fitted and evaluated on the same samples: the biased estimator the hold-out avoids."""

    def loglik(x):
        design = np.column_stack([np.ones(len(target)), x])
        coef, *_ = np.linalg.lstsq(design, target, rcond=None)
        resid = target - design @ coef
        cov = resid.T @ resid / len(target)
        _, logdet = np.linalg.slogdet(cov)
        quad = np.einsum("fi,ij,fj->f", resid, np.linalg.inv(cov), resid)
        return -0.5 * (quad + logdet)

    return float(np.mean(loglik(np.column_stack([own, cand])) - loglik(own)) / math.log(2.0))


def test_stderr_is_calibrated(weakly_informative):
    """Over 300 windows of F = 400, |estimate − truth| ≤ 1.96 stderr in ≈ 95 % (binomial 3σ ≈ ±0.038)."""
    truth = weakly_informative.mutual_information_bits()
    target, own, cand = weakly_informative.sample(np.random.default_rng(17), 300, 400)
    bits, stderr = estimate_voi_batch(target, own, cand)
    coverage = np.mean(np.abs(bits - truth) <= 1.96 * stderr)
    assert 0.88 <= coverage <= 0.99
    assert abs(bits.mean() - truth) < 3.0 * bits.std(ddof=1) / math.sqrt(bits.size)


def test_uncorrected_hold_out_is_biased_down_by_the_predicted_cost(independent):
    """Without the correction the plain hold-out mean of an independent candidate sits below 0 by the predicted
    finite-sample cost ½·d_y·[q₁/(n_fit − q₁ − 1) − q₀/(n_fit − q₀ − 1)] (q₁ = 5, q₀ = 3, n_fit = 200)."""
    target, own, cand = independent.sample(np.random.default_rng(19), 200, 400)
    raw, _ = estimate_voi_batch(target, own, cand, bias_correction=False)
    predicted = 0.5 * 2 * (5 / (200 - 6) - 3 / (200 - 4)) / math.log(2.0)
    spread_of_mean = raw.std(ddof=1) / math.sqrt(raw.size)
    assert predicted > 6.0 * spread_of_mean
    assert -raw.mean() == pytest.approx(predicted, abs=3.0 * spread_of_mean)


def test_ratio_variant_matches_its_closed_form(weakly_informative):
    """'ratio' estimates E[log₂ p(y|x_c) − log₂ p(y|x_v)] = ½ log₂(det Σ_{y|x_v} / det Σ_{y|x_c}) (< 0 here)."""
    truth = weakly_informative.ratio_bits()
    assert truth < -1.0
    target, own, cand = weakly_informative.sample(np.random.default_rng(23), 8, 2000)
    bits, stderr = estimate_voi_batch(target, own, cand, method="ratio")
    assert abs(bits.mean() / truth - 1.0) < 0.05
    assert np.all(np.abs(bits - truth) < 4.0 * stderr)


def test_no_own_state_gives_the_unconditional_mutual_information(informative):
    """d_x = 0: VoI = I(y; x_c) = ½ log₂(det Σ_y / det Σ_{y|x_c}); 'mi' and 'ratio' then coincide."""
    dx, dc, _ = informative.dims
    sigma_y = informative.conditional_cov(np.arange(0))
    sigma_y_c = informative.conditional_cov(np.arange(dx, dx + dc))
    truth = 0.5 * np.log2(np.linalg.det(sigma_y) / np.linalg.det(sigma_y_c))
    target, _, cand = informative.sample(np.random.default_rng(29), 8, 2000)
    bits, _ = estimate_voi_batch(target, None, cand)
    ratio, _ = estimate_voi_batch(target, np.zeros((8, 2000, 0)), cand, method="ratio")
    assert abs(bits.mean() / truth - 1.0) < 0.05
    np.testing.assert_allclose(ratio, bits, rtol=1e-9)


def test_batch_equals_single_pair_on_masked_windows():
    """Partially filled and holed windows: each pair of the batch equals estimate_voi on its valid samples."""
    rng = np.random.default_rng(31)
    n_pairs, window, dx, dc, dy = 12, 60, 2, 3, 2
    own = rng.normal(size=(n_pairs, window, dx))
    cand = rng.normal(size=(n_pairs, window, dc)) + 0.5 * own[:, :, :1]
    target = own @ rng.normal(size=(dx, dy)) + cand @ rng.normal(size=(dc, dy)) + rng.normal(size=(n_pairs, window, dy))
    valid = rng.random((n_pairs, window)) < 0.8
    valid[0] = True
    valid[1, :35] = False
    valid[2, :52] = False  # 8 samples: too few
    valid[3] = False
    own[4, 7] = np.nan  # a non-finite sample is dropped like an invalid one
    for method in ("mi", "ratio"):
        bits, stderr = estimate_voi_batch(target, own, cand, valid=valid, method=method)
        for p in range(n_pairs):
            keep = valid[p] & np.isfinite(own[p]).all(axis=1)
            single = estimate_voi(target[p, keep], own[p, keep], cand[p, keep], method=method)
            assert bits[p] == pytest.approx(single[0], rel=1e-9, abs=1e-12)
            assert stderr[p] == pytest.approx(single[1], rel=1e-9)
    assert (bits[2], stderr[2]) == (0.0, np.inf)
    assert (bits[3], stderr[3]) == (0.0, np.inf)
    assert np.all(np.isfinite(bits))


def test_agrees_with_a_plain_regression_reference():
    """The Cholesky/nested batch machinery equals a direct per-pair implementation of the same definitions."""
    rng = np.random.default_rng(37)
    n, dx, dc, dy = 150, 3, 2, 2
    own = rng.normal(size=(n, dx)) * [1.0, 20.0, 0.1] + [3.0, -50.0, 0.0]
    cand = rng.normal(size=(n, dc)) + own[:, :1] * 0.3
    gain_own = rng.normal(size=(dx, dy)) * [[1.0], [0.05], [10.0]]
    target = own @ gain_own + cand @ rng.normal(size=(dc, dy)) + rng.normal(size=(n, dy))
    for method in ("mi", "ratio"):
        for ridge in (1e-3, 0.5):
            got = estimate_voi(target, own, cand, ridge=ridge, method=method)
            want = _reference(target, own, cand, holdout=0.5, ridge=ridge, method=method)
            assert got == pytest.approx(want, rel=1e-8)


def _reference(target, own, cand, *, holdout, ridge, method):
    """Direct transcription of MODEL 8's estimator with this package's conventions (no constant columns)."""
    n_fit, n_hold = (int(v[0]) for v in holdout_split(np.array([len(target)]), holdout))
    features = {"own": own, "cand": cand, "both": np.column_stack([own, cand])}

    def model(x):
        x_fit, y_fit = x[:n_fit], target[:n_fit]
        mu_x, mu_y = x_fit.mean(axis=0), y_fit.mean(axis=0)
        s_x, s_y = x_fit.std(axis=0), y_fit.std(axis=0)
        zx, zy = (x_fit - mu_x) / s_x, (y_fit - mu_y) / s_y
        sxx, sxy, syy = zx.T @ zx / n_fit, zx.T @ zy / n_fit, zy.T @ zy / n_fit
        normal = sxx + ridge * np.eye(x.shape[1])
        coef = np.linalg.solve(normal, sxy)
        dof = np.trace(np.linalg.solve(normal, sxx))
        resid_cov = (syy + 1e-9 * np.eye(target.shape[1]) - coef.T @ sxy) * n_fit / (n_fit - 1 - dof)
        resid = (target[n_fit:] - mu_y) / s_y - ((x[n_fit:] - mu_x) / s_x) @ coef
        quad = np.einsum("fi,ij,fj->f", resid, np.linalg.inv(resid_cov), resid)
        loglik = -0.5 * (quad + np.linalg.slogdet(resid_cov)[1]) - np.log(s_y).sum()
        return loglik, dof / (n_fit - dof - 1)

    num, cost_num = model(features["both" if method == "mi" else "cand"])
    den, cost_den = model(features["own"])
    llr = (num - den) / math.log(2.0)
    correction = 0.5 * target.shape[1] * (cost_num - cost_den) / math.log(2.0)
    return llr.mean() + correction, llr.std(ddof=1) / math.sqrt(n_hold)


def test_invariant_to_units_and_offsets(informative):
    """Rescaling and shifting any column (metres → millimetres, absolute coordinates) leaves the VoI unchanged."""
    target, own, cand = informative.sample(np.random.default_rng(41), 1, 400)
    base = estimate_voi(target[0], own[0], cand[0])
    scaled = estimate_voi(target[0] * [1e3, 1e-2] + 1e4, own[0] * [1e-3, 1.0, 1e3] - 5e3, cand[0] * 1e2 + 1e5)
    assert scaled == pytest.approx(base, rel=1e-6)


def test_degenerate_candidates_are_finite_and_worthless(informative):
    """A constant column, a copy of an own column, and ridge = 0 on that rank-deficient design: finite, ≈ 0."""
    target, own, _ = informative.sample(np.random.default_rng(43), 1, 1000)
    target, own = target[0], own[0]
    degenerate = np.column_stack([np.full(len(own), 7.25), own[:, 1], 2.0 * own[:, 0] - own[:, 2]])
    for ridge in (1e-3, 0.0):
        bits, stderr = estimate_voi(target, own, degenerate, ridge=ridge)
        assert np.isfinite(bits) and np.isfinite(stderr)
        assert abs(bits) < max(3.0 * stderr, 1e-3)


def test_constant_target_dimension_changes_nothing(informative):
    """A target column that never varies adds no information and no bias correction."""
    target, own, cand = informative.sample(np.random.default_rng(47), 1, 600)
    one_dim = estimate_voi(target[0, :, :1], own[0], cand[0])
    padded = estimate_voi(np.column_stack([target[0, :, :1], np.full(600, 3.0)]), own[0], cand[0])
    assert padded == pytest.approx(one_dim, rel=1e-9)


def test_deterministic_relation_is_large_but_finite():
    rng = np.random.default_rng(53)
    own = rng.normal(size=(400, 2))
    cand = rng.normal(size=(400, 1))
    bits, stderr = estimate_voi(cand + own[:, :1], own, cand)
    assert 5.0 < bits < 20.0 and np.isfinite(stderr)


def test_too_few_samples_give_no_evidence():
    rng = np.random.default_rng(59)
    own, cand, target = rng.normal(size=(10, 4)), rng.normal(size=(10, 4)), rng.normal(size=(10, 2))
    assert estimate_voi(target, own, cand) == (0.0, math.inf)
    assert estimate_voi(np.full((300, 2), np.nan), own.repeat(30, 0), cand.repeat(30, 0)) == (0.0, math.inf)


def test_rejects_bad_arguments():
    x = np.zeros((20, 2))
    with pytest.raises(ValueError, match="method"):
        estimate_voi(x, x, x, method="kl")
    with pytest.raises(ValueError, match="holdout"):
        estimate_voi(x, x, x, holdout=1.0)
    with pytest.raises(ValueError, match="own"):
        estimate_voi(x, np.zeros((19, 2)), x)


def test_overflowing_data_give_no_evidence_instead_of_nan():
    rng = np.random.default_rng(61)
    own, cand, target = rng.normal(size=(100, 2)), rng.normal(size=(100, 1)), rng.normal(size=(100, 1))
    assert estimate_voi(target * 1e200, own * 1e200, cand * 1e200) == (0.0, math.inf)
    assert np.isfinite(estimate_voi(target * 1e-200, own * 1e150, cand)[0])
