"""The radio probe (MODEL 11): pinned output of a hand-checked scenario, malformed-input errors."""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import pytest

from isac_cosim.errors import UserError
from isac_cosim.radio.probe import main, probe_file, run_probe

DATA = Path(__file__).parent / "data" / "probe_two_rsu.json"


def load() -> dict:
    return json.loads(DATA.read_text())


def test_probe_pinned_two_rsu_scenario() -> None:
    """tests/radio/data/probe_two_rsu.json, checked by hand (defaults except K = 8, so Q = 128, w = 15.36 MHz).

    Constants: λ = c/28 GHz = 10.70687 mm; P_r = 23 dBm = 0.199526 W, p = P_r/K = 0.0249408 W per RU;
    σ²_tone = k_B·290·10^0.9·120 kHz = −114.1834 dBm, σ²_RU = 128·σ²_tone = −93.1113 dBm.

    Geometry (RSUs at (0, 0, 15) and (200, 0, 15), axes +x; vehicles at z = 1.5):
      v0 (40, 6): d₀₀ = √(40² + 6² + 13.5²) = 42.64094 m, u₀₀ = 40/d = 0.938066; d₁₀ = 160.68058 m, u₁₀ = −0.995764
      v1 (170, 6): d₁₁ = 33.44025 m, u₁₁ = −30/d = −0.897123; d₀₁ = 170.64070 m, u₀₁ = 0.996245
      v2 (110, 10): d₀₂ = 111.27556 m, u₀₂ = 0.988537; d₁₂ = 91.55463 m, u₁₂ = −0.983020
      v_r: v0 moves +20 m/s away from RSU 0: v_r = −20·u₀₀ = −18.7613 m/s.
    Path gain 20·log10(λ/(4πd)): d₀₀ → −93.98748 dB. Echo |β|² = λ²σ/((4π)³d⁴): d₀₀ → −127.57611 dB.

    SINR (MODEL 5), MRT gain toward the own vehicle p·M (both modes: CSI-MRT, and angle-MRT at the true u):
      v0, RU 1 (alone): p·M·|α₀₀|²/σ²_RU → 28.14440 dB.
      v0, RU 0: RSU 1 beams at v1 (u₁₁) and leaks toward v0 with the Dirichlet gain
        g(u₁₀ − u₁₁ = −0.098642) = sin²(32π·Δu/2)/(32 sin²(π·Δu/2)) = 1.234356, so I = p·|α₁₀|²·g = σ²_RU·10^0.248457
        and SINR = 28.14440 dB − 10·log10(1 + 10^0.248457) = 23.71651 dB (same in both modes: one RSU each).
      v1, RU 0: g(u₀₁ − u₀₀) = 0.174180 → 29.38588 dB.
      v2 (HDV), RUs 3 and 6, served by both RSUs: coherent p·M(|α₀₂| + |α₁₂|)²/σ²_RU = 26.72198 dB,
        non-coherent p·M(|α₀₂|² + |α₁₂|²)/σ²_RU = 23.75254 dB.
      Rates: v0 = w·[log2(1 + 10^2.371651) + log2(1 + 10^2.814440)] = 264.7472 Mbit/s; v2 is an HDV: 0.
    Sensing (MODEL 6), pair (RSU 0, v0) on RUs {0, 1}: G = 2·128·14 = 3584,
      SNR_tot = M·N_s·|β|²·(2·p·M)/σ²_tone = 45.15094 dB; CRB(u) = 6/(π²·1023·SNR) = 1.815022e-8,
      CRB(θ) = CRB(u)/(1 − u²) = 1.512102e-7 rad², B_rms² = (w/2)² + Δf²(Q² − 1)/12 = 7.86420e13 Hz² →
      CRB(d) = c²/(32π²B²SNR) = 1.105206e-4 m², T_rms² = T_sym²(14² − 1)/12 → CRB(v_r) = 8.575699e-3 m²/s².
      Pair (RSU 0, v2) on RUs {3, 6}: B_rms² = (3w/2)² + Δf²(Q² − 1)/12 = 5.50501e14 Hz², SNR 28.48802 dB,
      CRB(d) = 7.322027e-4 m². Pair (RSU 1, v1), one RU: G = 1792, SNR 46.36293 dB.
    """
    out = probe_file(DATA)
    assert out["d_m"][0][0] == pytest.approx(42.64094276631322, rel=1e-12)
    assert out["u"][1][1] == pytest.approx(-0.897122608, rel=1e-8)
    assert out["v_r_mps"][0][0] == pytest.approx(-18.76131127, rel=1e-9)
    assert out["pathgain_db"][0][0] == pytest.approx(-93.987480, abs=1e-6)
    assert out["echo_beta2_db"][0][0] == pytest.approx(-127.576114, abs=1e-6)
    assert out["theta_rad"][0][0] == pytest.approx(math.acos(0.938065563), rel=1e-8)
    for mode, jt_db in (("coherent_csi_mrt", 26.721981161), ("noncoherent_angle_mrt", 23.752544104)):
        m = out["modes"][mode]
        assert m["sinr_db"][0][:2] == pytest.approx([23.716506987, 28.144395139], abs=1e-8)
        assert m["sinr_db"][1][0] == pytest.approx(29.385877200, abs=1e-8)
        assert m["sinr_db"][2][3] == pytest.approx(jt_db, abs=1e-8) and m["sinr_db"][2][6] == m["sinr_db"][2][3]
        assert [x is None for x in m["sinr_db"][0]] == [False, False] + [True] * 6
        assert m["rate_bps"][0] == pytest.approx(264.7472e6, rel=1e-6) and m["rate_bps"][2] == 0.0
        rows = {(row["rsu"], row["veh"]): row for row in m["sensing"]}
        assert list(rows) == [(0, 0), (0, 2), (1, 1), (1, 2)]
        p00 = rows[(0, 0)]
        assert p00["G"] == 3584 and p00["d_m"] == pytest.approx(42.64094276631322, rel=1e-12)
        assert p00["snr_echo_tot_db"] == pytest.approx(45.150940330, abs=1e-8)
        assert p00["crb_u"] == pytest.approx(1.815021769e-08, rel=1e-8)
        assert p00["crb_theta_rad2"] == pytest.approx(1.512102328e-07, rel=1e-8)
        assert p00["crb_d_m2"] == pytest.approx(1.105205657e-04, rel=1e-8)
        assert p00["crb_vr_m2ps2"] == pytest.approx(8.575698783e-03, rel=1e-8)
        assert rows[(0, 2)]["crb_d_m2"] == pytest.approx(7.322026952e-04, rel=1e-8)
        assert rows[(0, 2)]["snr_echo_tot_db"] == pytest.approx(28.488020890, abs=1e-8)
        assert rows[(1, 1)]["G"] == 1792 and rows[(1, 1)]["snr_echo_tot_db"] == pytest.approx(46.362934161, abs=1e-8)


def test_main_prints_strict_json(capsys: pytest.CaptureFixture) -> None:
    assert main([str(DATA)]) == 0
    printed = json.loads(capsys.readouterr().out, parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert set(printed) == {"d_m", "u", "theta_rad", "v_r_mps", "pathgain_db", "echo_beta2_db", "modes"}
    assert set(printed["modes"]) == {"coherent_csi_mrt", "noncoherent_angle_mrt"}
    assert set(printed["modes"]["coherent_csi_mrt"]["sensing"][0]) == {
        "rsu", "veh", "G", "d_m", "u", "snr_echo_tot_db", "crb_u", "crb_theta_rad2", "crb_d_m2", "crb_vr_m2ps2"}


def broken(**changes) -> dict:
    data = copy.deepcopy(load())
    for key, value in changes.items():
        if value is None:
            del data[key]
        else:
            data[key] = value
    return data


@pytest.mark.parametrize("data,key,what", [
    (broken(rho=None), "rho", "missing"),
    (broken(rsu_pos=[[0.0, 0.0], [200.0, 0.0, 15.0]]), "rsu_pos", "expected an R×3 list of numbers"),
    (broken(veh_vel=[[0.0, 0.0, 0.0]]), "veh_vel", "expected a V×3 list of numbers (V = 3)"),
    (broken(rsu_axis=[[1.0, 0.0, 0.5], [1.0, 0.0, 0.0]]), "rsu_axis", "horizontal"),
    (broken(role=["CAV", "HDV", "truck"]), "role", "\"CAV\" or \"HDV\""),
    (broken(clusters=[[0], [2], [1, 0]]), "clusters", "RSU indices in 0..1"),
    (broken(rho=[[1, 1, 0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0, 0, 0], [0, 0, 0, 1, 0, 0, 1]]), "rho", "V×K list"),
    (broken(rho=[[1, 1, 0, 0, 0, 0, 0, 0], [1, 0, 0, 0, 0, 0, 0, 0], [1, 0, 0, 1, 0, 0, 1, 0]]), "rho",
     "OFDMA rule broken: RSU 0 would carry vehicles 0 and 2 on RU 0"),
    (broken(config={"n_resource_units": 7}), "config.n_resource_units", "does not divide"),
    (broken(config={"carrier_ghz": 28}), "config.carrier_ghz", "unknown key"),
    (broken(config={"n_antennas": 3.5}), "config.n_antennas", "positive integer"),
    (broken(extra=1), "extra", "unknown key"),
    (broken(veh_pos=[[0.0, 0.0, 15.0], [170.0, 6.0, 1.5], [110.0, 10.0, 1.5]]), "veh_pos", "distance 0"),
])
def test_malformed_input_is_a_one_line_error_naming_the_key(data: dict, key: str, what: str) -> None:
    with pytest.raises(UserError) as info:
        run_probe(data, "probe.json")
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"probe.json: key '{key}': ")
    assert what in message


def test_unreadable_files_name_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"config": {},\n "rsu_pos": [1, }')
    with pytest.raises(UserError, match=r"bad.json: not valid JSON \(line 2"):
        main([str(bad)])
    with pytest.raises(UserError, match="probe file not found"):
        main([str(tmp_path / "missing.json")])
    with pytest.raises(UserError, match="usage"):
        main([])
    top = tmp_path / "list.json"
    top.write_text("[1, 2]")
    with pytest.raises(UserError, match="list.json: expected a JSON object"):
        probe_file(top)
