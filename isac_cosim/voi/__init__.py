"""Value of information and the selection of exogenous information (MODEL 8).

* :mod:`~isac_cosim.voi.estimator` — VoI(c → v) = I(y; x_c | x_v) as a plug-in Gaussian conditional MI with
  degrees-of-freedom-corrected residual covariances and an absolute floor Φ: finite and bounded on every window.
* :mod:`~isac_cosim.voi.tracker` — :class:`VoITracker`, rolling sample windows per (CAV, candidate) pair with the
  target H_voi ahead, and cached scores.
* :mod:`~isac_cosim.voi.compact` — ŝ_v = {c : VoI ≥ DL_th} and the compact augmented state.

Pure arrays in and out (ARCHITECTURE "Boundaries").
"""

from isac_cosim.voi.compact import compact_state, select_by_threshold
from isac_cosim.voi.estimator import METHODS, estimate_voi, estimate_voi_batch, plugin_voi, voi_bound, window_scatter
from isac_cosim.voi.tracker import VoITracker

__all__ = ["METHODS", "VoITracker", "compact_state", "estimate_voi", "estimate_voi_batch", "plugin_voi",
           "select_by_threshold", "voi_bound", "window_scatter"]
