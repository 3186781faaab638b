"""Value of information and the selection of exogenous information (MODEL 8).

* :mod:`~isac_cosim.voi.estimator` — VoI(c → v) = I(y; x_c | x_v) by hold-out Monte Carlo over conditional
  Gaussian fits, one pair (:func:`estimate_voi`) or P pairs at once (:func:`estimate_voi_batch`).
* :mod:`~isac_cosim.voi.tracker` — :class:`VoITracker`, rolling windows of samples per (CAV, candidate) pair.
* :mod:`~isac_cosim.voi.compact` — ŝ_v = {c : VoI ≥ DL_th} and the compact augmented state.

Pure arrays in and out (ARCHITECTURE "Boundaries").
"""

from isac_cosim.voi.compact import compact_state, select_by_threshold
from isac_cosim.voi.estimator import METHODS, estimate_voi, estimate_voi_batch, holdout_split, min_fit_samples
from isac_cosim.voi.tracker import VoITracker

__all__ = [
    "METHODS",
    "VoITracker",
    "compact_state",
    "estimate_voi",
    "estimate_voi_batch",
    "holdout_split",
    "min_fit_samples",
    "select_by_threshold",
]
