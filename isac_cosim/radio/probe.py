"""The radio probe: one short-term slot from an explicit JSON snapshot (MODEL 11).

``isac-cosim radio probe FILE.json`` prints the JSON that :func:`probe_file` returns. Input keys (all required):

* ``config``: an object with any of ``carrier_hz``, ``tone_spacing_hz``, ``n_tones``, ``n_resource_units``,
  ``n_symbols``, ``n_antennas``, ``rsu_power_dbm``, ``noise_figure_db``, ``rcs_m2``, ``slot_s`` (missing ones take
  the MODEL 3 defaults; ``slot_s`` defaults to 0.01 s and is checked but no output depends on it);
* ``rsu_pos`` (R×3), ``rsu_axis`` (R×3, horizontal, normalised here), ``veh_pos`` (V×3, antenna positions),
  ``veh_vel`` (V×3), ``role`` (V × "CAV"/"HDV"), ``clusters`` (V lists of RSU indices), ``rho`` (V×K 0/1).

Output keys: ``d_m``, ``u``, ``theta_rad``, ``v_r_mps``, ``pathgain_db``, ``echo_beta2_db`` (each R×V) and
``modes`` with ``coherent_csi_mrt`` and ``noncoherent_angle_mrt``, each holding ``sinr_db`` (V×K, null where
ρ = 0), ``rate_bps`` (V; 0 for HDVs, which decode nothing) and ``sensing``: one row per (RSU, vehicle) pair the
RSU beams toward, ordered by RSU then vehicle, with ``rsu``, ``veh``, ``G``, ``d_m``, ``u``, ``snr_echo_tot_db``,
``crb_u``, ``crb_theta_rad2``, ``crb_d_m2``, ``crb_vr_m2ps2``. Beams are CSI-MRT (coherent joint transmission) or
angle-MRT steered at the true direction (non-coherent), at the full per-RU power P_r/K. Non-finite numbers
(e.g. an infinite CRB) are written as null.

A malformed file raises :class:`UserError` with a one-line message naming the file and the key.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from isac_cosim.config import RadioConfig
from isac_cosim.errors import NumericalError, UserError
from isac_cosim.jsonio import finite
from isac_cosim.radio.allocation import Allocation, OfdmaError, validate_allocation
from isac_cosim.radio.beams import angle_mrt, csi_mrt
from isac_cosim.radio.channel import path_gain_db
from isac_cosim.radio.geometry import SlotGeometry, pair_geometry
from isac_cosim.radio.sensing import echo_beta2
from isac_cosim.radio.slot import RadioOutcome, evaluate_slot

INPUT_KEYS = ("config", "rsu_pos", "rsu_axis", "veh_pos", "veh_vel", "role", "clusters", "rho")
CONFIG_KEYS = {"carrier_hz": float, "tone_spacing_hz": float, "n_tones": int, "n_resource_units": int,
               "n_symbols": int, "n_antennas": int, "rsu_power_dbm": float, "noise_figure_db": float,
               "rcs_m2": float, "slot_s": float}
DEFAULT_SLOT_S = 0.01


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


class _Reader:
    """Validates the keys of one probe input, raising one-line UserErrors that name the source and key."""

    def __init__(self, data: Any, source: str) -> None:
        self.source = source
        if not isinstance(data, dict):
            raise UserError(f"{source}: expected a JSON object with keys {', '.join(INPUT_KEYS)}")
        missing = [k for k in INPUT_KEYS if k not in data]
        if missing:
            raise UserError(f"{source}: key '{missing[0]}': missing (required keys: {', '.join(INPUT_KEYS)})")
        unknown = [k for k in data if k not in INPUT_KEYS]
        if unknown:
            raise UserError(f"{source}: key '{unknown[0]}': unknown key (known keys: {', '.join(INPUT_KEYS)})")
        self.data = data

    def fail(self, key: str, what: str) -> UserError:
        return UserError(f"{self.source}: key '{key}': {what}")

    def matrix(self, key: str, rows: int | None, row_symbol: str) -> np.ndarray:
        value = self.data[key]
        article = "an" if row_symbol == "R" else "a"
        want = f"expected {article} {row_symbol}×3 list of numbers"
        if not isinstance(value, list) or not value or (rows is not None and len(value) != rows):
            extra = f" ({row_symbol} = {rows})" if rows is not None else ""
            raise self.fail(key, want + extra)
        if not all(isinstance(row, list) and len(row) == 3 and all(_is_number(x) for x in row) for row in value):
            raise self.fail(key, want)
        return np.array(value, dtype=np.float64)

    def config(self) -> tuple[RadioConfig, float]:
        value = self.data["config"]
        if not isinstance(value, dict):
            raise self.fail("config", f"expected an object with keys among {', '.join(CONFIG_KEYS)}")
        kwargs: dict[str, Any] = {}
        for name, raw in value.items():
            if name not in CONFIG_KEYS:
                raise self.fail(f"config.{name}", f"unknown key (known keys: {', '.join(CONFIG_KEYS)})")
            if CONFIG_KEYS[name] is int:
                if not (isinstance(raw, int) and not isinstance(raw, bool) and raw > 0):
                    raise self.fail(f"config.{name}", f"expected a positive integer, got {raw!r}")
            elif not _is_number(raw) or (name not in ("rsu_power_dbm", "noise_figure_db") and raw <= 0):
                kind = "a number" if name in ("rsu_power_dbm", "noise_figure_db") else "a positive number"
                raise self.fail(f"config.{name}", f"expected {kind}, got {raw!r}")
            kwargs[name] = CONFIG_KEYS[name](raw)
        slot_s = kwargs.pop("slot_s", DEFAULT_SLOT_S)
        cfg = RadioConfig(**kwargs)
        if cfg.n_tones % cfg.n_resource_units:
            raise self.fail("config.n_resource_units",
                            f"{cfg.n_resource_units} does not divide n_tones = {cfg.n_tones} (MODEL 3)")
        return cfg, slot_s

    def axes(self, n_rsu: int) -> np.ndarray:
        axis = self.matrix("rsu_axis", n_rsu, "R")
        length = np.linalg.norm(axis, axis=1)
        if np.any(length == 0) or np.any(np.abs(axis[:, 2]) > 1e-9 * length):
            raise self.fail("rsu_axis", "expected non-zero horizontal ULA axes (z = 0), one per RSU")
        return axis / length[:, None]

    def roles(self, n_veh: int) -> np.ndarray:
        value = self.data["role"]
        if not isinstance(value, list) or len(value) != n_veh or any(x not in ("CAV", "HDV") for x in value):
            raise self.fail("role", f"expected a list of V = {n_veh} strings, each \"CAV\" or \"HDV\"")
        return np.array([x == "CAV" for x in value], dtype=bool)

    def clusters(self, n_veh: int, n_rsu: int) -> np.ndarray:
        value = self.data["clusters"]
        want = f"expected V = {n_veh} lists of distinct RSU indices in 0..{n_rsu - 1}"
        if not isinstance(value, list) or len(value) != n_veh:
            raise self.fail("clusters", want)
        for row in value:
            if (not isinstance(row, list)
                    or not all(isinstance(r, int) and not isinstance(r, bool) and 0 <= r < n_rsu for r in row)
                    or len(set(row)) != len(row)):
                raise self.fail("clusters", want)
        width = max((len(row) for row in value), default=0)
        out = np.full((n_veh, max(width, 1)), -1, dtype=np.int64)
        for v, row in enumerate(value):
            out[v, :len(row)] = row
        return out

    def rho(self, n_veh: int, n_ru: int) -> np.ndarray:
        value = self.data["rho"]
        want = f"expected a V×K list of 0/1 (V = {n_veh}, K = config.n_resource_units = {n_ru})"
        if not isinstance(value, list) or len(value) != n_veh:
            raise self.fail("rho", want)
        for row in value:
            if not isinstance(row, list) or len(row) != n_ru or any(x not in (0, 1) or isinstance(x, float)
                                                                    for x in row):
                raise self.fail("rho", want)
        return np.array(value, dtype=bool).reshape(n_veh, n_ru)


def _json_number(x: float) -> float | None:
    return finite(float(x))


def _table(arr: np.ndarray) -> list:
    return finite(arr.tolist())


def _mode(out: RadioOutcome, rho: np.ndarray) -> dict:
    with np.errstate(divide="ignore"):
        sinr_db = np.where(rho, 10.0 * np.log10(np.where(rho, out.sinr, 1.0)), np.nan)
        snr_db = 10.0 * np.log10(out.snr_echo_tot)
    sensing = []
    for p in range(out.pair_rsu.size):
        r, v = int(out.pair_rsu[p]), int(out.pair_veh[p])
        sensing.append({
            "rsu": r, "veh": v, "G": int(out.G[p]), "d_m": _json_number(out.d_m[r, v]),
            "u": _json_number(out.u[r, v]), "snr_echo_tot_db": _json_number(snr_db[p]),
            "crb_u": _json_number(out.crb_u[p]), "crb_theta_rad2": _json_number(out.crb_theta_rad2[p]),
            "crb_d_m2": _json_number(out.crb_d_m2[p]), "crb_vr_m2ps2": _json_number(out.crb_vr_m2ps2[p])})
    return {"sinr_db": _table(sinr_db), "rate_bps": finite(out.rate_bps.tolist()),
            "sensing": sensing}


def run_probe(data: Any, source: str = "probe") -> dict:
    """Evaluate the slot described by ``data`` (the parsed probe JSON) and return the MODEL 11 output dict.

    Raises UserError "SOURCE: key 'KEY': what was expected" for malformed input, including a broken OFDMA rule.
    """
    reader = _Reader(data, source)
    cfg, _slot_s = reader.config()
    rsu = reader.matrix("rsu_pos", None, "R")
    axis = reader.axes(rsu.shape[0])
    pos = reader.matrix("veh_pos", None, "V")
    vel = reader.matrix("veh_vel", pos.shape[0], "V")
    n_rsu, n_veh = rsu.shape[0], pos.shape[0]
    is_cav = reader.roles(n_veh)
    alloc = Allocation(reader.clusters(n_veh, n_rsu), reader.rho(n_veh, cfg.n_resource_units))
    try:
        validate_allocation(alloc, n_rsu, cfg.n_resource_units)
    except OfdmaError as exc:
        raise reader.fail("rho", str(exc)) from None
    geom = SlotGeometry(rsu, axis, pos, vel, is_cav)
    try:
        pg = pair_geometry(geom)
    except NumericalError as exc:
        raise reader.fail("veh_pos", f"{exc} (a vehicle cannot sit at an RSU's array)") from None
    modes = {}
    for name, beams in (("coherent_csi_mrt", csi_mrt()), ("noncoherent_angle_mrt", angle_mrt(pg.u))):
        modes[name] = _mode(evaluate_slot(geom, beams, alloc, cfg, np.random.default_rng(0)), alloc.rho)
    return {
        "d_m": _table(pg.d_m), "u": _table(pg.u), "theta_rad": _table(np.arccos(np.clip(pg.u, -1.0, 1.0))),
        "v_r_mps": _table(pg.v_r_mps), "pathgain_db": _table(path_gain_db(pg.d_m, cfg.wavelength_m)),
        "echo_beta2_db": _table(10.0 * np.log10(echo_beta2(pg.d_m, cfg.wavelength_m, cfg.rcs_m2))),
        "modes": modes,
    }


def probe_file(path: str | Path) -> dict:
    """Read a probe JSON file and return :func:`run_probe`'s output; errors name the file."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise UserError(f"{p}: probe file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read the probe file ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{p}: not valid JSON (line {exc.lineno}, column {exc.colno}: {exc.msg})") from None
    return run_probe(data, str(p))


def main(argv: Sequence[str]) -> int:
    """``isac-cosim radio probe FILE.json``: print the probe's JSON; raises UserError on bad input."""
    args = list(argv)
    if len(args) != 1:
        raise UserError("usage: isac-cosim radio probe FILE.json")
    print(json.dumps(probe_file(args[0]), indent=2, allow_nan=False))
    return 0
