"""Observation encodings of the RL environment core (no SUMO)."""

from __future__ import annotations

from isac_cosim.config import load_config


def test_cav_slot_estimate_counts_the_cavs_of_the_demand():
    """tiny.rou.xml: 8 CAVs (vType 'cav', isac.role CAV) depart at 1, 3, …, 15 s; the estimate is ⌈1.1·expected⌉ + 4
    of the CAVs departing before the episode's horizon (warm-up + duration)."""
    import math

    from isac_cosim.env.core import estimate_cav_slots
    from isac_cosim.traffic.setup import prepare
    from scenario_paths import TINY

    cfg = load_config(None, ["time.warmup_s=0"])
    for duration, departed in ((30.0, 8), (6.0, 3), (0.5, 0)):
        run = prepare(TINY, cfg, duration_s=duration)
        assert estimate_cav_slots(run) == max(1, math.ceil(1.1 * departed) + 4), duration
