"""Typed configuration: defaults from MODEL 3/7, YAML loading, CLI overrides and one-line errors."""

from __future__ import annotations

import math

import pytest

from isac_cosim.config import Config, describe, dump_config, load_config
from isac_cosim.errors import ConfigError


def test_derived_radio_quantities_follow_model_3():
    """λ, B, the symbol time and the noise per tone are computed from the numerology (the plain defaults are not
    restated here: ``test_every_key_is_documented`` lists them)."""
    cfg = Config()
    r = cfg.radio
    assert r.wavelength_m == pytest.approx(10.71e-3, rel=1e-3)
    assert r.bandwidth_hz == pytest.approx(122.88e6)
    assert r.symbol_s == pytest.approx(8.92e-6, rel=1e-3)
    assert 10 * math.log10(r.noise_tone_w * 1e3) == pytest.approx(-114.2, abs=0.05)


def test_yaml_and_overrides(tmp_path):
    p = tmp_path / "c.yaml"
    p.write_text("radio:\n  n_antennas: 16\ntraffic:\n  rsus: [{x_m: 1, y_m: 2, axis_deg: 90}]\n")
    cfg = load_config(p, ["radio.n_resource_units=8", "traffic.dynamics.lag_s=0.05"])
    assert cfg.radio.n_antennas == 16 and cfg.radio.n_resource_units == 8
    assert cfg.traffic.dynamics.lag_s == 0.05
    assert cfg.traffic.rsus[0].axis_deg == 90.0 and cfg.traffic.rsus[0].height_m == 15.0


def test_round_trip(tmp_path):
    cfg = load_config(None, ["seed=7", "voi.threshold_bits=0.2"])
    dump_config(cfg, tmp_path / "r.yaml")
    assert load_config(tmp_path / "r.yaml") == cfg


@pytest.mark.parametrize("text, message", [
    ("radio:\n  n_antennas: -4\n", "radio.n_antennas: expected a positive integer, got -4"),
    ("radio:\n  n_antenas: 4\n", "radio.n_antenas: unknown key"),
    ("voi:\n  threshold_bits: -0.1\n", "voi.threshold_bits: expected a non-negative number, got -0.1"),
    ("time:\n  short_slots: 0\n", "time.short_slots: expected a positive integer, got 0"),
    ("radio:\n  n_antennas: many\n", "radio.n_antennas: expected an integer, got 'many'"),
    ("recording:\n  enabled: 1\n", "recording.enabled: expected true or false, got 1"),
    ("radio: [1, 2]\n", "radio: expected a mapping"),
    ("traffic:\n  rsu_mode: magic\n", "traffic.rsu_mode: expected one of"),
    ("control:\n  request_budget: -1\n", "control.request_budget: expected a positive integer or 'auto', got -1"),
    ("control:\n  request_budget: 0\n", "control.request_budget: expected a positive integer or 'auto', got 0"),
    ("control:\n  request_budget: many\n", "control.request_budget: expected a positive integer or 'auto', got 'many'"),
    ("control:\n  request_budget: 1.5\n", "control.request_budget: expected an integer or a string, got 1.5"),
    ("voi:\n  target: truth\n", "voi.target: expected one of 'spacing', 'decision', got 'truth'"),
    ("voi:\n  selection: all\n", "voi.selection: expected one of 'threshold', 'fill', got 'all'"),
    ("voi:\n  decision_floor_mps2: 0\n", "voi.decision_floor_mps2: expected a positive number, got 0"),
])
def test_bad_values_name_file_and_key(tmp_path, text, message):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert str(err.value).startswith(f"{p}: ")
    assert message in str(err.value)
    assert "\n" not in str(err.value)


def test_override_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"--set radio.beam: expected one of .*, got .foo."):
        load_config(None, ["radio.beam=foo"])
    with pytest.raises(ConfigError, match="expected section.key=value"):
        load_config(None, ["radio.beam"])


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path / "nope.yaml")
    p = tmp_path / "broken.yaml"
    p.write_text("radio: {n_antennas: [\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(p)


def test_every_key_is_documented():
    rows = describe()
    assert len(rows) > 60
    assert all(help_text for _, _, help_text in rows)
    assert ("radio.n_antennas", "32") in [(k, d) for k, d, _ in rows]


def test_exponent_without_dot_is_a_number(tmp_path):
    p = tmp_path / "e.yaml"
    p.write_text("voi:\n  threshold_bits: 1e9\nradio:\n  carrier_hz: 28e9\n")
    cfg = load_config(p)
    assert cfg.voi.threshold_bits == 1e9 and cfg.radio.carrier_hz == 28e9


def test_request_budget_is_auto_or_a_positive_integer():
    assert load_config().control.request_budget == "auto"
    assert load_config(None, ["control.request_budget=8"]).control.request_budget == 8
    assert load_config(None, ["control.request_budget=auto"]).control.request_budget == "auto"
    cfg = load_config()
    assert (cfg.voi.target, cfg.voi.selection, cfg.voi.decision_floor_mps2) == ("spacing", "threshold", 0.1)
