"""Figures of sweep results and of learning curves: tolerant reading, the files written, the data drawn."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from isac_cosim.errors import UserError
from isac_cosim.experiments.figures import draw, plot_sweep, plot_training, read_curves


def write_csv(path, header, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def test_learning_curves_are_read_through_aliases_and_split_by_policy(tmp_path):
    write_csv(tmp_path / "train.csv", ["Train/Step", "ttc_mean_s", "CR_ratio", "kl_bits", "u_mps2", "junk"],
              [[i * 10, 5 + i, 0.1, 0.9 - 0.1 * i, 0.2, "x"] for i in range(5)])
    write_csv(tmp_path / "baselines.csv", ["episode", "policy", "ttc", "spacing_error_mean_m"],
              [[e, p, 3.0 + e, 1.0] for p in ("dou_lite", "liu_lite") for e in range(3)])
    (tmp_path / "notes.csv").write_text("")
    curves = {c["label"]: c for c in read_curves(tmp_path)}
    assert set(curves) == {"train", "dou_lite", "liu_lite"}
    assert curves["train"]["x_name"] == "step" and list(curves["train"]["x"]) == [0, 10, 20, 30, 40]
    assert set(curves["train"]["series"]) == {"ttc", "cr", "kl", "input_accel"}
    assert np.allclose(curves["train"]["series"]["kl"], [0.9, 0.8, 0.7, 0.6, 0.5])
    assert curves["liu_lite"]["x_name"] == "episode" and list(curves["liu_lite"]["series"]["ttc"]) == [3, 4, 5]
    files, missing = plot_training(tmp_path, tmp_path / "figs")
    assert missing == ["training_reward"], "no reward column: that figure is not drawn"
    assert sorted(f.name for f in files) == sorted(f"{n}.{e}" for n in ("fig1_convergence", "fig3ef_kl_spacing",
                                                                         "fig4_control") for e in ("png", "pdf"))


def test_a_folder_without_any_known_column_is_refused(tmp_path):
    write_csv(tmp_path / "x.csv", ["a", "b"], [[1, 2]])
    with pytest.raises(UserError, match="no learning-curve CSV"):
        plot_training(tmp_path, tmp_path / "figs")
    with pytest.raises(UserError, match="not found"):
        draw(tmp_path / "missing", tmp_path / "figs")


def test_sweep_figures_without_sweep_json_infer_the_axes_from_the_column_order(tmp_path):
    rows = [{"study": "main", "radio.n_antennas": m, "policy": p, "seed": s, "status": "ok", "error": None,
             "run_dir": "r", "point_id": f"{m}{p}{s}", "wall_s": 1.0, "ttc_mean_s": 3.0 + m / 8 + s}
            for m in (8, 16, 32) for p in ("none", "voi") for s in (0, 1)]
    files = plot_sweep(rows, None, tmp_path)
    assert [f.name for f in files] == ["sweep_main_radio_n_antennas.png", "sweep_main_radio_n_antennas.pdf"]
    assert files[0].stat().st_size > 10_000
