"""Data collection in worker processes: the same seeds and actions give the same batches as in-process
environments, and a two-worker training runs (needs SUMO; slow: each worker process imports torch and SUMO)."""

from __future__ import annotations

import pytest
import torch

from agents.training.envpool import EnvPool, _LocalEnv
from isac_cosim.cli import main
from isac_cosim.config import load_config
from scenario_paths import TINY

pytestmark = [pytest.mark.sumo, pytest.mark.slow]


def test_worker_processes_match_in_process_environments():
    cfg = load_config(None, ["time.warmup_s=8", "time.duration_s=1"])
    pool = EnvPool(TINY, cfg, 2, n_cav_slots=11)
    try:
        got = [pool.reset([7, 8])]
        g = torch.Generator().manual_seed(0)
        lay = pool.layout
        actions = [(torch.rand(2, 11, lay.cav_act_dim, generator=g) * 2 - 1,
                    torch.rand(2, lay.n_rsu, lay.rsu_act_dim, generator=g) * 2 - 1) for _ in range(30)]
        got += [pool.step(c, r) for c, r in actions]
    finally:
        pool.close()
    for w, seed in enumerate((7, 8)):
        spec = pool.spec
        env = _LocalEnv(spec)
        try:
            want = [env.reset(seed)] + [env.step(c[w].numpy(), r[w].numpy()) for c, r in actions]
        finally:
            env.close()
        for k, (batch, ref) in enumerate(zip(got, want)):
            for key, value in ref.items():
                assert torch.equal(batch.get(key if len(key) > 1 else key[0])[w].reshape(value.shape),
                                   torch.from_numpy(value)), (w, k, key)


def test_two_workers_train(tmp_path):
    sets = ["time.warmup_s=8", "time.duration_s=1", "agents.hidden=[16]", "train.workers=2", "train.warmup_steps=50",
            "train.log_every=100", "train.checkpoint_every=100"]
    args = ["train", "--scenario", str(TINY), "--steps", "200", "--out", str(tmp_path / "w2"), "--quiet"]
    assert main(args + [x for s in sets for x in ("--set", s)]) == 0
    episodes = (tmp_path / "w2" / "episodes.csv").read_text().splitlines()
    assert len(episodes) == 1 + 2, "one episode on each of the two workers"
    assert [line.split(",")[3] for line in episodes[1:]] == ["100000", "100001"]
