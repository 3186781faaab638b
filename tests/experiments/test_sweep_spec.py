"""Sweep files: validation before anything runs, expansion into points, results tables (no SUMO run)."""

from __future__ import annotations

import math

import pytest
import yaml

from isac_cosim.config import load_config
from isac_cosim.errors import UserError
from isac_cosim.experiments.results import build_rows, read_results, write_tables
from isac_cosim.experiments.sweep import load_sweep
from scenario_paths import TINY, URBAN


def write(tmp_path, data, name="s.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def base(**extra):
    return {"scenario": str(TINY), "policies": ["none", "nearest"], "seeds": 2, **extra}


def test_a_grid_is_the_product_of_its_axes_times_policies_and_seeds(tmp_path):
    sweep = load_sweep(write(tmp_path, base(axes={"radio.n_antennas": [8, 16, 32], "radio.rsu_power_dbm": [20, 23]})),
                       out_dir=tmp_path / "o")
    assert len(sweep.points) == 3 * 2 * 2 * 2
    combos = {(dict(p.memberships[0][1])["radio.n_antennas"], dict(p.memberships[0][1])["radio.rsu_power_dbm"],
               p.policy, p.seed) for p in sweep.points}
    assert len(combos) == 24
    p = next(p for p in sweep.points if p.memberships[0][1] == (("radio.n_antennas", 16), ("radio.rsu_power_dbm", 20)))
    assert p.config["radio"]["n_antennas"] == 16 and p.config["radio"]["rsu_power_dbm"] == 20.0
    assert p.config["seed"] == p.seed


def test_identical_points_of_two_studies_run_once_and_belong_to_both(tmp_path):
    data = base(studies={"antennas": {"axes": {"radio.n_antennas": [16, 32]}},
                         "power": {"axes": {"radio.rsu_power_dbm": [20, 23]}}})
    sweep = load_sweep(write(tmp_path, data), out_dir=tmp_path / "o")
    # the defaults are M = 32 and 23 dBm: (antennas, 32) and (power, 23) are the same configuration
    assert len(sweep.points) == (2 + 2 - 1) * 2 * 2
    shared = [p for p in sweep.points if len(p.memberships) == 2]
    assert len(shared) == 4 and {s for p in shared for s, _ in p.memberships} == {"antennas", "power"}


def test_point_ids_are_stable_and_change_with_any_setting(tmp_path):
    a = load_sweep(write(tmp_path, base(axes={"radio.n_antennas": [8, 16]})), out_dir=tmp_path / "o")
    b = load_sweep(write(tmp_path, base(axes={"radio.n_antennas": [8, 16]})), out_dir=tmp_path / "o")
    c = load_sweep(write(tmp_path, base(axes={"radio.n_antennas": [8, 16]}, set={"radio.noise_figure_db": 7})),
                   out_dir=tmp_path / "o")
    assert [p.point_id for p in a.points] == [p.point_id for p in b.points]
    assert not {p.point_id for p in a.points} & {p.point_id for p in c.points}
    assert len({p.point_id for p in a.points}) == len(a.points)


def test_the_resolved_configuration_equals_the_same_keys_given_with_set(tmp_path):
    cfg_file = tmp_path / "c.yaml"
    cfg_file.write_text("time:\n  warmup_s: 3\n")
    data = base(config="c.yaml", set={"time.duration_s": 4},
                studies={"rsus": {"axes": {"n": {"values": [
                    {"value": 1, "set": {"traffic.rsu_mode": "yaml", "traffic.rsus": [{"x_m": 10, "y_m": 5}]}}]}}}})
    sweep = load_sweep(write(tmp_path, data), out_dir=tmp_path / "o")
    p = sweep.points[0]
    direct = load_config(cfg_file, ["time.duration_s=4", "traffic.rsu_mode=yaml", "traffic.rsus=[{x_m: 10, y_m: 5}]",
                                    f"seed={p.seed}"])
    assert load_config(None, extra=p.config) == direct


def test_route_file_axes_and_composite_values(tmp_path):
    demand = URBAN.parent
    data = {"scenario": str(URBAN), "policies": ["none"], "seeds": 1, "studies": {
        "demand": {"axes": {"route_files": [str(demand / "demand_low.rou.xml"),
                                            [str(demand / "demand_high_hdv0.2.rou.xml")]]}},
        "cavs": {"axes": {"n_cav": {"label": "CAVs", "values": [
            {"value": 30, "set": {"route_files": [str(demand / "demand_low.rou.xml")], "traffic.role_mode": "random",
                                  "traffic.cav_share": 0.5}}]}}}}}
    sweep = load_sweep(write(tmp_path, data), out_dir=tmp_path / "o")
    shown = [dict(p.memberships[0][1]) for p in sweep.points]
    assert {"route_files": "demand_low"} in shown and {"route_files": "demand_high_hdv0.2"} in shown
    cav = next(p for p in sweep.points if p.memberships[0][0] == "cavs")
    assert cav.route_files == (str(demand / "demand_low.rou.xml"),) and cav.config["traffic"]["cav_share"] == 0.5
    assert sweep.meta()["studies"][1]["axes"][0] == {"name": "n_cav", "label": "CAVs", "numeric": True, "values": [30]}


def test_an_optional_checkpoint_that_does_not_exist_is_skipped_with_a_note(tmp_path):
    data = base(policies=["none", {"name": "ckpt:later/policy.pt", "optional": True}], axes={"radio.n_antennas": [8]})
    sweep = load_sweep(write(tmp_path, data), out_dir=tmp_path / "o")
    assert sweep.policies == ("none",) and "optional policy ckpt:later/policy.pt skipped" in sweep.notes[0]


@pytest.mark.parametrize("change, message", [
    ({"axes": {"radio.n_antenas": [8]}}, "axes.radio.n_antenas[0]: radio.n_antenas: unknown key"),
    ({"axes": {"radio.n_antennas": [8, "x"]}}, "axes.radio.n_antennas[1]: radio.n_antennas: expected an integer"),
    ({"axes": {"radio.n_antennas": [-8]}}, "radio.n_antennas: expected a positive integer, got -8"),
    ({"axes": {"radio.n_antennas": []}}, "axes.radio.n_antennas: empty axis"),
    ({"axes": {"radio.n_antennas": [8, 8]}}, "a value is listed twice"),
    ({"scenario": None}, "scenario: required"),
    ({"scenario": "nowhere.sumocfg"}, "scenario: nowhere.sumocfg not found"),
    ({"policies": ["none", "magic"]}, "policies[1]: unknown policy 'magic'"),
    ({"policies": []}, "policies: expected a non-empty list"),
    ({"seeds": 0}, "seeds: expected a positive number of seeds"),
    ({"seeds": [1, 1]}, "seeds: expected"),
    ({"set": {"time.duration_s": "long"}}, "set: time.duration_s: expected a number"),
    ({"metrics": "cr_ratio"}, "metrics: expected a non-empty list"),
    ({"bogus": 1}, "bogus: unknown key"),
    ({"studies": {"a": {"axes": {"radio.n_antennas": [8]}}}}, "either axes (one study) or studies"),
    ({"axes": {"route_files": ["missing.rou.xml"]}}, "axes.route_files[0]: missing.rou.xml not found"),
    ({"axes": {"n": {"values": [{"value": 1}]}}}, "axes.n[0]: expected {value: X, set:"),
    ({"axes": {"n": {"values": [{"value": 1, "set": {"traffic.cav_share": 1.5}}]}}},
     "axes.n[0]: traffic.cav_share: expected a number in [0, 1]"),
    ({"axes": {"n": {"values": [{"value": [1], "set": {"traffic.cav_share": 0.5}}]}}}, "must be a number or a string"),
    ({"axes": {"n": {"values": [{"value": 1, "set": {"traffic.rsu_mode": "yaml"}}]}}}, "zero RSUs"),
])
def test_bad_sweep_files_are_rejected_with_one_line_naming_the_entry(tmp_path, change, message):
    data = {**base(axes={"radio.n_antennas": [8]}), **change}
    data = {k: v for k, v in data.items() if v is not None}
    with pytest.raises(UserError) as exc:
        load_sweep(write(tmp_path, data, "bad.yaml"), out_dir=tmp_path / "o")
    text = str(exc.value)
    assert text.startswith("bad.yaml: ") and message in text and "\n" not in text, text
    assert not (tmp_path / "o").exists()


def _result(pid, status="ok", **metrics):
    return {"point_id": pid, "status": status, "error": None if status == "ok" else "boom", "metrics": metrics,
            "wall_s": 1.5}


def test_results_tables_hold_every_axis_seed_metric_and_run_dir_and_read_back(tmp_path):
    sweep = load_sweep(write(tmp_path, base(axes={"radio.n_antennas": [8, 16]})), out_dir=tmp_path / "o")
    results = {p.point_id: _result(p.point_id, cr_ratio=0.1 * i, ttc_mean_s=None, label="x")
               for i, p in enumerate(sweep.points[:-1])}
    last = sweep.points[-1]
    results[last.point_id] = _result(last.point_id, "failed")
    rows, cols = build_rows(sweep.points, results, tmp_path / "o", None, ["radio.n_antennas"])
    assert cols == ["cr_ratio", "ttc_mean_s"], "numeric metrics only (null counts as a missing number)"
    columns = ["study", "radio.n_antennas", "policy", "seed", "status", "error", "run_dir", "point_id", "wall_s", *cols]
    out = tmp_path / "o"
    write_tables(out, rows, columns, sweep.meta())
    assert not list(out.glob(".*.tmp")), "no temporary file is left behind"
    for name in ("results.parquet", "results.csv"):
        back, meta = read_results(out / name)
        if name.endswith(".parquet"):
            assert meta["studies"][0]["axes"][0]["values"] == [8, 16], "the parquet file carries the sweep's axes"
        else:
            assert meta is None, "a CSV alone has no metadata (sweep.json is read when it is beside it)"
        assert [r["seed"] for r in back] == [p.seed for p in sweep.points]
        assert [r["radio.n_antennas"] for r in back] == [8, 8, 8, 8, 16, 16, 16, 16]
        assert back[-1]["status"] == "failed" and back[-1]["error"] == "boom" and back[-1]["cr_ratio"] is None
        assert [r["cr_ratio"] for r in back[:-1]] == pytest.approx([0.1 * i for i in range(7)])
        assert all(r["ttc_mean_s"] is None for r in back)
        assert back[0]["run_dir"] == "runs/main/n_antennas=8/none-seed0"


def test_sweep_series_are_the_mean_and_t_interval_over_seeds():
    from isac_cosim.experiments.figures import sweep_series
    from isac_cosim.experiments.stats import mean_ci95

    rows = [{"study": "main", "m": 8, "policy": "a", "seed": s, "status": "ok", "ttc": 2.0 + s} for s in range(4)]
    rows += [{"study": "main", "m": 16, "policy": "a", "seed": s, "status": "ok", "ttc": 5.0} for s in range(3)]
    rows += [{"study": "main", "m": 16, "policy": "a", "seed": 3, "status": "ok", "ttc": float("nan")}]
    series = sweep_series(rows, "m", [8, 16, 32], "a", "ttc")
    assert [s[0] for s in series] == [8, 16], "a value without data is left out"
    assert series[0][1:] == mean_ci95([2.0, 3.0, 4.0, 5.0]) and series[0][2] == pytest.approx(
        3.182446 * math.sqrt(5 / 3) / 2, rel=1e-6)
    assert series[1][1:3] == (5.0, 0.0) and series[1][3] == 3


def test_reproduce_paper_shrinks_a_sweep_to_fewer_policies_seeds_and_seconds():
    from isac_cosim.experiments.reproduce import shrink

    data = {"policies": ["voi", "none", {"name": "ckpt:x.pt", "optional": True}, "all"], "seeds": 5,
            "set": {"radio.n_antennas": 32}}
    out = shrink(data, 1, 20.0, None, ["voi", "ckpt:x.pt"])
    assert out["policies"] == ["voi", {"name": "ckpt:x.pt", "optional": True}] and out["seeds"] == 1
    assert out["set"] == {"radio.n_antennas": 32, "time.duration_s": 20.0}
    assert data["policies"][3] == "all" and data["seeds"] == 5, "the sweep file's data is not modified"
    assert shrink(data, None, None, None)["policies"] == data["policies"]


def test_a_resumed_sweeps_wall_time_adds_up_and_a_skip_only_run_adds_nothing(tmp_path):
    from isac_cosim.experiments.executor import accumulate_wall_s

    assert accumulate_wall_s(tmp_path, 600.0) == 600.0
    assert accumulate_wall_s(tmp_path, 0.0) == 600.0, "a run that only skipped points adds nothing"
    assert accumulate_wall_s(tmp_path, 30.5) == 630.5
    (tmp_path / "wall_time.json").write_text("not json")
    assert accumulate_wall_s(tmp_path, 5.0) == 5.0, "an unreadable record starts again"
