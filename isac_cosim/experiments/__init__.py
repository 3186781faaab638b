"""Experiments over many runs: policy evaluation with confidence intervals (``evaluate``), tables and figures."""
