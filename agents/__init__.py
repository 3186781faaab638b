"""Decision policies for isac-cosim: heuristic baselines (``baselines.py``) and learned agents."""
