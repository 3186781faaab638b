"""Shared linear-Gaussian cases for the VoI tests (MODEL 8 "Validation case")."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest


@dataclass(frozen=True)
class LinearGaussian:
    """y = A x_v + B x_c + n with correlated x_v, x_c (x_c = G x_v + m); all jointly Gaussian, non-zero means.

    The exact conditional covariances come from the joint covariance of [x_v, x_c, y].
    """

    cov_own: np.ndarray  # (d_x, d_x)
    mix: np.ndarray  # G (d_c, d_x)
    cov_cand_noise: np.ndarray  # (d_c, d_c)
    gain_own: np.ndarray  # A (d_y, d_x)
    gain_cand: np.ndarray  # B (d_y, d_c)
    cov_noise: np.ndarray  # (d_y, d_y)
    mean: np.ndarray  # (d_x + d_c + d_y,) offsets added to [x_v, x_c, y]

    @property
    def dims(self) -> tuple[int, int, int]:
        return self.gain_own.shape[1], self.gain_cand.shape[1], self.gain_own.shape[0]

    def joint_cov(self) -> np.ndarray:
        dx, dc, dy = self.dims
        lin = np.zeros((dx + dc + dy, dx + dc + dy))
        lin[:dx, :dx] = np.eye(dx)
        lin[dx:dx + dc, :dx] = self.mix
        lin[dx:dx + dc, dx:dx + dc] = np.eye(dc)
        lin[dx + dc:, :dx] = self.gain_own + self.gain_cand @ self.mix
        lin[dx + dc:, dx:dx + dc] = self.gain_cand
        lin[dx + dc:, dx + dc:] = np.eye(dy)
        sources = np.zeros_like(lin)
        sources[:dx, :dx] = self.cov_own
        sources[dx:dx + dc, dx:dx + dc] = self.cov_cand_noise
        sources[dx + dc:, dx + dc:] = self.cov_noise
        return lin @ sources @ lin.T

    def conditional_cov(self, given: np.ndarray) -> np.ndarray:
        """Σ_{y | columns `given`} from the joint covariance (Schur complement)."""
        dx, dc, dy = self.dims
        joint = self.joint_cov()
        y = np.arange(dx + dc, dx + dc + dy)
        if given.size == 0:
            return joint[np.ix_(y, y)]
        cross = joint[np.ix_(y, given)]
        return joint[np.ix_(y, y)] - cross @ np.linalg.solve(joint[np.ix_(given, given)], cross.T)

    def mutual_information_bits(self, floor: np.ndarray | None = None) -> float:
        """I(y; x_c | x_v) = ½ log₂(det Σ_{y|x_v} / det Σ_{y|x_v,x_c}); with ``floor`` φ, the MODEL 8 closed form
        ½ log₂(det(Σ_{y|x_v} + Φ) / det(Σ_{y|x_v,x_c} + Φ)), Φ = diag(φ²)."""
        dx, dc, dy = self.dims
        phi = np.zeros((dy, dy)) if floor is None else np.diag(np.asarray(floor) ** 2)
        own = self.conditional_cov(np.arange(dx)) + phi
        both = self.conditional_cov(np.arange(dx + dc)) + phi
        return 0.5 * np.log2(np.linalg.det(own) / np.linalg.det(both))

    def ratio_bits(self, floor: np.ndarray | None = None) -> float:
        """½ log₂(det(Σ_{y|x_v} + Φ) / det(Σ_{y|x_c} + Φ)) (the paper's ratio variant; Φ = 0 without a floor)."""
        dx, dc, dy = self.dims
        phi = np.zeros((dy, dy)) if floor is None else np.diag(np.asarray(floor) ** 2)
        own = self.conditional_cov(np.arange(dx)) + phi
        cand = self.conditional_cov(np.arange(dx, dx + dc)) + phi
        return 0.5 * np.log2(np.linalg.det(own) / np.linalg.det(cand))

    def sample(self, rng: np.random.Generator, n_windows: int, window: int):
        """Draws ``n_windows`` independent windows: target (P, F, d_y), own (P, F, d_x), cand (P, F, d_c)."""
        dx, dc, dy = self.dims
        shape = (n_windows, window)
        own = rng.multivariate_normal(np.zeros(dx), self.cov_own, size=shape)
        cand = own @ self.mix.T + rng.multivariate_normal(np.zeros(dc), self.cov_cand_noise, size=shape)
        target = (own @ self.gain_own.T + cand @ self.gain_cand.T
                  + rng.multivariate_normal(np.zeros(dy), self.cov_noise, size=shape))
        return (target + self.mean[dx + dc:], own + self.mean[:dx], cand + self.mean[dx:dx + dc])


def _case(gain_cand_scale: float) -> LinearGaussian:
    return LinearGaussian(
        cov_own=np.array([[1.0, 0.4, 0.0], [0.4, 1.5, -0.3], [0.0, -0.3, 0.8]]),
        mix=np.array([[0.7, 0.0, -0.5], [0.0, 0.6, 0.4]]),
        cov_cand_noise=np.array([[0.6, 0.1], [0.1, 0.5]]),
        gain_own=np.array([[1.0, -0.5, 0.3], [0.2, 0.8, -0.6]]),
        gain_cand=gain_cand_scale * np.array([[1.2, -0.7], [0.5, 1.0]]),
        cov_noise=np.array([[0.3, 0.1], [0.1, 0.2]]),
        mean=np.array([5.0, -3.0, 100.0, 20.0, -7.0, 10.0, -2.0]),
    )


@pytest.fixture
def informative() -> LinearGaussian:
    """d_y = 2, d_x = 3, d_c = 2, correlated x_v and x_c, I(y; x_c | x_v) ≈ 2 bit."""
    return _case(1.0)


@pytest.fixture
def weakly_informative() -> LinearGaussian:
    """Same structure, I(y; x_c | x_v) ≈ 0.5 bit."""
    return _case(0.35)


@pytest.fixture
def independent() -> LinearGaussian:
    """B = 0: x_c is correlated with x_v but carries no information about y beyond it."""
    return _case(0.0)
