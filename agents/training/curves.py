"""Learning curves of a training run: ``curves.csv`` and ``episodes.csv``, mirrored to ``train.mcap``.

Two row kinds, each a CSV file (flushed after every row, so a killed run leaves complete rows) and an MCAP
channel (JSON messages with a JSON Schema, non-finite values as null). ``train.mcap`` is written by the log's
crash-safe writer (:class:`~isac_cosim.recording.mcapfile.McapFile`: as ``train.mcap.part``, unchunked so every
message reaches the file at once, fsynced and renamed to ``train.mcap`` when the run closes its logs; a killed run
leaves the ``.part``, readable by scanning):

* ``/train/progress`` (``curves.csv``): every ``train.log_every`` environment steps: counters, the mean CAV reward
  per long-term transition and its terms (``cav_r_risk``, ``cav_r_collision``, ``cav_r_rear``, ``cav_r_efficiency``,
  MODEL 14.3), the share of long-term decisions where the shield cut the residual, the mean RSU
  reward per agent and step in the window, the exploration noise, each learner's updates, buffer size, last losses
  and mean Q, and the metrics of the last finished episode;
* ``/train/episode`` (``episodes.csv``): one row per worker and episode: seed, mean CAV and RSU reward, and the
  run summary's safety and radio metrics (TTC, CR ratio, collisions, CRB, delivery ratio).

The MCAP log time is the training experience in simulated time: environment steps × δ. On ``--resume`` both CSV
files are cut back to the checkpoint (rewritten under a temporary name and renamed, so a kill leaves the old or the
new file) and ``train.mcap`` is rewritten from them, so the files always agree.
"""

from __future__ import annotations

import csv
import functools
import json
from collections.abc import Sequence
from pathlib import Path

from isac_cosim.files import write_atomic
from isac_cosim.jsonio import json_text
from isac_cosim.recording.mcapfile import McapFile

EPISODE_METRICS = ("ttc_mean_s", "ttc_p05_s", "cr_ratio", "collisions", "crb_theta_mean_rad2", "crb_d_mean_m2",
                   "delivery_ratio", "spacing_error_mean_m", "velocity_error_mean_mps", "voi_selected_mean_bits")
"""Run-summary keys copied into each episode row."""


def progress_columns(learners: Sequence[str]) -> list[str]:
    """The columns of ``curves.csv`` (``progress`` rows): step counters, wall time, noise, mean rewards and
    their terms, the shield's clip rate (with the request learner its mean reward and delivered reports per long-term
    transition, ``req_reward``, ``req_items``), per learner its updates, buffer size, losses and mean Q, then the last
    episode's TTC, CR ratio and collisions."""
    cols = ["step", "iteration", "episode", "wall_s", "steps_per_s", "noise_std", "cav_reward", "rsu_reward",
            *[f"cav_r_{t}" for t in REWARD_TERMS], "shield_clip_rate"]
    if "cav_req" in learners:
        cols += ["req_reward", "req_items"]
    for name in learners:
        cols += [f"{name}_updates", f"{name}_buffer", f"{name}_loss_value", f"{name}_loss_actor", f"{name}_q"]
    return cols + ["last_ttc_mean_s", "last_cr_ratio", "last_collisions"]


REWARD_TERMS = ("risk", "collision", "rear", "efficiency")
"""The CAV reward terms logged apart (``isac_cosim.env.rewards.TERMS``): their mean per long-term transition."""
EPISODE_COLUMNS = ["step", "episode", "worker", "seed", "cav_reward", "rsu_reward", *EPISODE_METRICS]


def _schema(title: str, columns: Sequence[str]) -> bytes:
    props = {c: {"type": ["number", "null"]} for c in columns}
    return json.dumps({"title": title, "type": "object", "properties": props}).encode()


def _numbers(row: dict) -> dict:
    """The row's values as JSON numbers: scalars of NumPy or torch as float, None as it is."""
    return {k: v if v is None or isinstance(v, (int, float)) else float(v) for k, v in row.items()}


def _write_csv(path: Path, columns: Sequence[str], rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


class CurveLog:
    """The two CSV files and ``train.mcap`` of a run directory (module docstring)."""

    TOPICS = {"progress": ("/train/progress", "curves.csv"), "episode": ("/train/episode", "episodes.csv")}
    MCAP_NAME = "train.mcap"

    def __init__(self, out_dir: Path, learners: Sequence[str], short_slot_s: float, resume_step: int | None) -> None:
        self.out_dir = out_dir
        self.columns = {"progress": progress_columns(learners), "episode": list(EPISODE_COLUMNS)}
        self.slot_ns = int(round(short_slot_s * 1e9))
        kept: dict[str, list[dict]] = {}
        for kind, (_, name) in self.TOPICS.items():
            path = out_dir / name
            rows = []
            if resume_step is not None and path.is_file():
                with open(path, newline="") as f:
                    rows = [r for r in csv.DictReader(f) if int(float(r["step"])) <= resume_step]
            kept[kind] = rows
            write_atomic(path, functools.partial(_write_csv, columns=self.columns[kind], rows=rows))
        self._files = {kind: open(out_dir / name, "a", newline="") for kind, (_, name) in self.TOPICS.items()}
        self._writers = {kind: csv.DictWriter(f, fieldnames=self.columns[kind]) for kind, f in self._files.items()}
        self._open_mcap()
        for kind, rows in kept.items():
            for r in rows:
                self._mcap_row(kind, {k: (float(v) if v not in ("", None) else None) for k, v in r.items()})

    def _open_mcap(self) -> None:
        """A new ``train.mcap.part`` (the previous session's ``train.mcap`` is removed: it is rewritten from the
        CSV files)."""
        path = self.out_dir / self.MCAP_NAME
        path.unlink(missing_ok=True)
        self._mcap = McapFile(path, chunked=False)
        self._channels = {}
        for kind, (topic, _) in self.TOPICS.items():
            schema = self._mcap.schema(topic.strip("/").replace("/", "."), "jsonschema",
                                       _schema(topic, self.columns[kind]))
            self._channels[kind] = self._mcap.channel(topic, "json", schema)

    def _mcap_row(self, kind: str, row: dict) -> None:
        t = int(row.get("step") or 0) * self.slot_ns
        self._mcap.write(self._channels[kind], t, json_text(_numbers(row)).encode())

    def write(self, kind: str, row: dict) -> None:
        """Append one row (missing columns stay empty) to the CSV and the MCAP log, and flush both."""
        row = {k: row.get(k) for k in self.columns[kind]}
        self._writers[kind].writerow({k: ("" if v is None else v) for k, v in row.items()})
        self._files[kind].flush()
        self._mcap_row(kind, row)
        self._mcap.flush()

    def close(self) -> None:
        """Close the CSV files and finish the MCAP log (``train.mcap``)."""
        for f in self._files.values():
            f.close()
        self._mcap.close()
