"""Axis labels with units for config keys and metrics (figures and tables).

A few common names get a hand-written label; any other name is labelled from its own words and the unit its
suffix names (``_m`` metres, ``_dbm`` dBm, ``_rad2`` rad², ...; STYLE: names carry their units), so a new metric
in ``metrics.json`` or a new config key is labelled without editing this module.
"""

from __future__ import annotations

KEY_LABELS = {
    "radio.n_antennas": "antennas per RSU M",
    "radio.rsu_power_dbm": "RSU transmit power [dBm]",
    "radio.n_resource_units": "resource units K",
    "traffic.cav_share": "CAV share",
    "route_files": "demand file",
}

METRIC_LABELS = {
    "cr_ratio": "CR ratio",
    "ttc_mean_s": "mean TTC [s]",
    "ttc_median_s": "median TTC [s]",
    "ttc_p05_s": "5th-percentile TTC [s]",
    "tet_s_per_veh_h": "TET [s per vehicle-hour]",
    "crb_theta_mean_rad2": "mean CRB of θ [rad²]",
    "crb_d_mean_m2": "mean CRB of d [m²]",
    "delivery_ratio": "delivery ratio",
    "sum_rate_mbps": "mean sum rate [Mbit/s]",
    "rate_outage": "rate-constraint outage",
    "collisions": "collisions",
    "spacing_error_mean_m": "mean spacing error [m]",
    "velocity_error_mean_mps": "mean velocity error [m/s]",
}

SUFFIX_UNITS = (
    ("_s_per_veh_h", "s per vehicle-hour"), ("_mps2", "m/s²"), ("_mps", "m/s"), ("_rad2", "rad²"), ("_m2", "m²"),
    ("_mbps", "Mbit/s"), ("_bps", "bit/s"), ("_dbm", "dBm"), ("_db", "dB"), ("_hz", "Hz"), ("_bits", "bit"),
    ("_deg", "°"), ("_rad", "rad"), ("_ms", "ms"), ("_m", "m"), ("_s", "s"),
)


def _words_and_unit(name: str) -> str:
    leaf = name.split(".")[-1]
    for suffix, unit in SUFFIX_UNITS:
        if leaf.endswith(suffix) and len(leaf) > len(suffix):
            return f"{leaf[: -len(suffix)].replace('_', ' ')} [{unit}]"
    return leaf.replace("_", " ")


def key_label(name: str) -> str:
    """Label of a sweep axis named by a config key (or any other axis name)."""
    return KEY_LABELS.get(name) or _words_and_unit(name)


def metric_label(name: str) -> str:
    """Label of a metric of ``metrics.json``, with its unit."""
    return METRIC_LABELS.get(name) or _words_and_unit(name)
