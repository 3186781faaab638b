"""`scripts/reproduce_paper.py --quick`: every sweep of the paper's figures runs with tiny budgets, every figure file
is produced and the results page holds the claims table and links every figure (needs SUMO; a few minutes)."""

from __future__ import annotations

import csv
import re
import subprocess
import sys
import time

import pytest

from scenario_paths import REPO

pytestmark = pytest.mark.sumo


def test_reproduce_paper_quick_produces_every_figure_and_the_results_page(tmp_path):
    training = tmp_path / "train"
    training.mkdir()
    with open(training / "curves.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "episode", "reward", "ttc", "cr", "crb", "kl", "spacing_error", "velocity_error", "accel"])
        for step in range(0, 2000, 20):
            w.writerow([step, step // 200, -1 + step / 2000, 5 + step / 1000, 0.1 - step / 40000, 1e-4 / (1 + step),
                        0.9 * 0.999 ** step, 2.0, 0.5, 0.1])
    evaluation = tmp_path / "ev"  # the shape of an `isac-cosim evaluate` folder
    evaluation.mkdir()
    (evaluation / "results.md").write_text("| policy | seeds |\n|---|---|\n| `genie` | 10 |\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.bar([0, 1], [1, 2])
    fig.savefig(evaluation / "results_paired.png")
    plt.close(fig)
    out = tmp_path / "out"
    bad = subprocess.run([sys.executable, str(REPO / "scripts" / "reproduce_paper.py"), "--quick", "--out", str(out),
                          "--evaluation", str(tmp_path / "nothing")], capture_output=True, text=True, cwd=tmp_path)
    assert bad.returncode == 2 and "no results.md" in bad.stderr and not out.exists()
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(REPO / "scripts" / "reproduce_paper.py"), "--quick", "--out", str(out),
                           "--training", str(training), "--evaluation", str(evaluation)], capture_output=True,
                          text=True, cwd=tmp_path, timeout=600)
    wall = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stderr[-3000:]
    print(f"reproduce_paper.py --quick: {wall:.0f} s (CI budget: 5 minutes on an otherwise idle machine)")
    figures = out / "figures"
    expected = ["fig2_cavs_n_cav", "fig2_hdvs_n_hdv", "fig2_rsus_n_rsu", "fig3_antennas_radio_n_antennas",
                "fig3_power_radio_rsu_power_dbm", "fig1_convergence", "fig3ef_kl_spacing", "fig4_control",
                "training_reward"]
    for name in expected:
        for ext in ("png", "pdf"):
            assert (figures / f"{name}.{ext}").stat().st_size > 5_000, f"{name}.{ext}"
    page = (out / "results.md").read_text()
    assert "Quick mode" in page and "| Fig. 2 (a) | TTC vs number of CAVs |" in page
    linked = set(re.findall(r"\]\(figures/([^)]+)\.png\)", page))
    assert linked == set(expected) | {"eval_ev_paired"}
    assert "### Evaluation `ev`" in page and "| `genie` | 10 |" in page
    for sweep in ("fig2", "fig3"):
        rows = list(csv.DictReader(open(out / sweep / "results.csv")))
        assert rows and {r["status"] for r in rows} == {"ok"}
        assert {r["policy"] for r in rows} == {"voi", "dou_lite", "liu_lite"}
