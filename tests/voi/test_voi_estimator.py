"""The MODEL 8 plug-in Gaussian conditional MI: closed forms, independence, calibration, degenerate windows."""

from __future__ import annotations

import numpy as np
import pytest

from isac_cosim.voi import estimate_voi, estimate_voi_batch, voi_bound, window_scatter

TINY_FLOOR = np.array([1e-6, 1e-6])
"""A floor far below the targets' spread: the estimator then targets the plain closed form."""
PHYSICAL_FLOOR = np.array([0.5, 0.5])
"""A floor comparable to the residual spread of the informative case: it visibly lowers the closed form."""


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_the_closed_form_within_5_percent_at_f_2000(informative, seed):
    target, own, cand = informative.sample(np.random.default_rng(seed), 1, 2000)
    bits, stderr = estimate_voi(target[0], own[0], cand[0], floor=TINY_FLOOR)
    truth = informative.mutual_information_bits()
    assert truth > 1.5
    assert bits == pytest.approx(truth, rel=0.05)
    assert 0 < stderr < 0.05


def test_the_floor_enters_as_in_the_closed_form(informative):
    target, own, cand = informative.sample(np.random.default_rng(7), 1, 2000)
    bits, _ = estimate_voi(target[0], own[0], cand[0], floor=PHYSICAL_FLOOR)
    floored = informative.mutual_information_bits(PHYSICAL_FLOOR)
    assert floored < 0.8 * informative.mutual_information_bits()
    assert bits == pytest.approx(floored, rel=0.05)


def test_ratio_variant_matches_its_closed_form(informative):
    """The ratio variant can be negative (here x_v predicts y better than x_c alone); mean of 8 windows of 2000."""
    target, own, cand = informative.sample(np.random.default_rng(3), 8, 2000)
    bits, stderr = estimate_voi_batch(target, own, cand, floor=TINY_FLOOR, method="ratio")
    assert informative.ratio_bits() < -0.1
    assert np.mean(bits) == pytest.approx(informative.ratio_bits(), abs=3 * np.std(bits) / np.sqrt(8))


def test_an_independent_candidate_scores_zero_within_two_standard_errors(independent):
    target, own, cand = independent.sample(np.random.default_rng(11), 50, 400)
    bits, stderr = estimate_voi_batch(target, own, cand, floor=TINY_FLOOR)
    assert (bits >= 0).all()
    assert np.mean(bits <= 2 * stderr) >= 0.9
    assert np.mean(bits) < 2 * np.median(stderr)


@pytest.mark.parametrize("case", ["informative", "weakly_informative"])
def test_standard_error_is_calibrated(case, request):
    """Coverage of ±1.96·stderr around the floored closed form over 300 independent windows of F = 200."""
    model = request.getfixturevalue(case)
    target, own, cand = model.sample(np.random.default_rng(5), 300, 200)
    bits, stderr = estimate_voi_batch(target, own, cand, floor=PHYSICAL_FLOOR)
    truth = model.mutual_information_bits(PHYSICAL_FLOOR)
    coverage = np.mean(np.abs(bits - truth) <= 1.96 * stderr)
    assert 0.88 <= coverage <= 0.995, coverage
    spread = np.std(bits)
    assert 0.6 < np.median(stderr) / spread < 1.6, "stderr tracks the spread across windows"


def _degenerate_windows(rng):
    f = 200
    own = rng.normal(size=(f, 3))
    cand = rng.normal(size=(f, 2))
    busy = rng.normal(size=(f, 2)) * 5.0
    regime = np.concatenate([np.full((f // 2, 2), 3.0) + 1e-9 * rng.normal(size=(f // 2, 2)), busy[: f // 2]])
    return {
        "constant target": (np.ones((f, 2)), own, cand),
        "constant features": (busy, np.ones((f, 3)), np.ones((f, 2))),
        "collinear features": (busy, own, np.stack([own[:, 0], 2 * own[:, 0]], axis=1)),
        "duplicated candidate": (busy, own, np.stack([cand[:, 0], cand[:, 0]], axis=1)),
        "regime change between halves": (regime, own, cand),
        "quiet fit half (the old estimator's 440–660 bit case)": (regime, own, np.concatenate(
            [np.zeros((f // 2, 2)), rng.normal(size=(f // 2, 2))])),
        "fewer samples than regressors": (busy[:5], own[:5], cand[:5]),
        "exact kinematic identity": (np.stack([own[:, 0], own[:, 1]], axis=1), own, cand),
    }


@pytest.mark.parametrize("name", list(_degenerate_windows(np.random.default_rng(0))))
def test_degenerate_windows_are_finite_non_negative_and_bounded(name):
    target, own, cand = _degenerate_windows(np.random.default_rng(0))[name]
    floor = np.array([0.1, 0.1])
    bits, stderr = estimate_voi(target, own, cand, floor=floor)
    assert np.isfinite(bits) and bits >= 0.0
    assert bits <= voi_bound(target, floor) + 1e-9
    assert not np.isnan(stderr)


def test_an_independent_candidate_on_a_regime_changing_window_is_near_zero():
    """The issue's synthetic case: true VoI 0, near-deterministic older half, busy newer half. The hold-out estimator
    returned 440–660 bits here."""
    rng = np.random.default_rng(4)
    f = 200
    own = np.concatenate([np.zeros((f // 2, 3)), rng.normal(size=(f // 2, 3))])
    target = np.concatenate([np.full((f // 2, 2), 1.0), own[f // 2:, :2] + 0.5 * rng.normal(size=(f // 2, 2))])
    cand = rng.normal(size=(f, 2))
    bits, stderr = estimate_voi(target, own, cand, floor=np.array([0.1, 0.1]))
    assert bits <= 2 * stderr + 0.05


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="floor"):
        estimate_voi(np.zeros((10, 2)), None, np.zeros((10, 1)), floor=np.array([0.0, 1.0]))
    with pytest.raises(ValueError, match="method"):
        estimate_voi(np.zeros((10, 2)), None, np.zeros((10, 1)), floor=np.ones(2), method="magic")
    with pytest.raises(ValueError):
        estimate_voi_batch(np.zeros((2, 10, 2)), None, np.zeros((3, 10, 1)), floor=np.ones(2))


def _plain_window_scatter(samples: np.ndarray, valid: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """The plain NumPy reference of ``window_scatter`` (its compiled pass: shift, counts, column sums)."""
    ok = np.isfinite(samples).all(axis=2)
    if valid is not None:
        ok &= valid
    first = np.argmax(ok, axis=1)
    rows = np.arange(samples.shape[0])
    ref = np.where(ok[rows, first][:, None], samples[rows, first], 0.0)
    x = np.where(ok[..., None], samples - ref[:, None, :], 0.0)
    n = ok.sum(axis=1).astype(np.float64)
    total = x.sum(axis=1)
    scatter = np.matmul(np.swapaxes(x, 1, 2), x)
    scatter -= total[:, :, None] * total[:, None, :] / np.maximum(n, 1.0)[:, None, None]
    return n, scatter


@pytest.mark.parametrize("dim", [2, 3, 10])
@pytest.mark.parametrize("kind", ["prefix", "holes", "valid"])
def test_window_scatter_equals_its_plain_reference_to_the_bit(dim, kind):
    """The compiled pass sums in sample order, NumPy's order for D ≥ 2 (for D = 1 NumPy sums pairwise), so the
    counts and scatters are the plain reference's to the bit: windows filled to a prefix (the tracker's), with
    non-finite holes, or with an explicit ``valid`` mask (an empty window included)."""
    rng = np.random.default_rng(dim)
    samples = rng.normal(size=(9, 200, dim)) * 10.0 + 100.0
    count = rng.integers(0, 201, 9)
    count[0] = 0
    for p, c in enumerate(count):
        samples[p, c:] = np.nan
    valid = None
    if kind == "holes":
        samples[rng.random(samples.shape) < 0.05] = np.inf
    elif kind == "valid":
        valid = rng.random((9, 200)) < 0.7
    n, scatter = window_scatter(samples, valid)
    n_ref, scatter_ref = _plain_window_scatter(samples, valid)
    np.testing.assert_array_equal(n, n_ref)
    np.testing.assert_array_equal(scatter, scatter_ref)
