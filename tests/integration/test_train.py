"""``isac-cosim train`` on the tiny scenario end to end: files, bit-for-bit resume, bad input, evaluation of the
trained policy in its own action mode (needs SUMO)."""

from __future__ import annotations

import csv
import json
import shutil

import pytest
import torch

from isac_cosim.cli import main
from scenario_paths import TINY

pytestmark = pytest.mark.sumo

SETS = ["time.warmup_s=8", "time.duration_s=2", "agents.hidden=[32,32]", "train.warmup_steps=100",
        "train.log_every=100", "train.checkpoint_every=200", "train.update_every=5", "agents.target_update=soft",
        "agents.batch_size=32"]
"""Episodes of 200 steps on tiny (8 s of SUMO warm-up, then 2 s); checkpoints at the episode boundaries."""


def train(out, steps: int, *extra: str) -> int:
    args = ["train", "--scenario", str(TINY), "--steps", str(steps), "--out", str(out), "--quiet", *extra]
    return main(args)


def with_sets(*sets: str) -> list[str]:
    return [x for s in sets for x in ("--set", s)]


def test_train_on_tiny_writes_its_files_and_resumes_bit_for_bit(tmp_path, capsys):
    """A 400-step run (checkpoints at 200 and 400; 2 episodes) against a copy cut back to its step-200
    checkpoint and resumed to 400: the networks, optimisers, buffers' sampler state, RNG and curves agree exactly.
    The resume point sits between episodes; test_maddpg_training covers resuming inside one."""
    a = tmp_path / "a"
    assert train(a, 400, *with_sets(*SETS, "train.keep_checkpoints=5")) == 0
    names = sorted(p.name for p in (a / "checkpoints").glob("step-*"))
    assert names == ["step-0000000200", "step-0000000400"]
    for f in ("config.yaml", "manifest.json", "curves.csv", "episodes.csv", "train.mcap", "policy.pt"):
        assert (a / f).is_file(), f
    rows = list(csv.DictReader(open(a / "curves.csv")))
    assert [int(r["step"]) for r in rows] == [100, 200, 300, 400]
    assert float(rows[-1]["cav_reward"]) <= 0, "MODEL 14.3: zero in free, safe flow, negative with risk"
    assert int(rows[-1]["cav_long_updates"]) > 0 and int(rows[-1]["rsu_updates"]) > 0
    terms = sum(float(rows[-1][f"cav_r_{t}"]) for t in ("risk", "collision", "rear", "efficiency"))
    assert terms == pytest.approx(float(rows[-1]["cav_reward"]), abs=1e-6), "the logged terms add up"
    episodes = list(csv.DictReader(open(a / "episodes.csv")))
    assert len(episodes) == 2 and all(float(e["ttc_mean_s"]) > 0 for e in episodes)
    assert [int(e["seed"]) for e in episodes] == [100000, 100001]

    b = tmp_path / "b"
    b.mkdir()
    for f in ("config.yaml", "manifest.json", "curves.csv", "episodes.csv"):
        shutil.copy(a / f, b / f)
    (b / "checkpoints").mkdir()
    shutil.copytree(a / "checkpoints" / "step-0000000200", b / "checkpoints" / "step-0000000200")
    (b / "checkpoints" / "LATEST").write_text("step-0000000200\n")
    assert train(b, 400, "--resume") == 0
    sa = torch.load(a / "checkpoints" / "step-0000000400" / "state.pt", weights_only=False)
    sb = torch.load(b / "checkpoints" / "step-0000000400" / "state.pt", weights_only=False)
    for group in ("actors", "learners", "obs_norm", "noise"):
        for name in sa["agent"][group]:
            flat_a = _tensors(sa["agent"][group][name])
            flat_b = _tensors(sb["agent"][group][name])
            assert flat_a.keys() == flat_b.keys()
            assert all(torch.equal(flat_a[k], flat_b[k]) for k in flat_a), (group, name)
    assert torch.equal(sa["rng"], sb["rng"])
    drop = ("wall_s", "steps_per_s")
    ra = [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(open(a / "curves.csv"))]
    rb = [{k: v for k, v in r.items() if k not in drop} for r in csv.DictReader(open(b / "curves.csv"))]
    assert ra == rb
    manifest = json.loads((b / "manifest.json").read_text())
    assert manifest["resumes"][-1]["at_step"] == 200


def _tensors(d, prefix: str = "") -> dict:
    out = {}
    if torch.is_tensor(d):
        return {prefix: d}
    if isinstance(d, dict):
        for k, v in d.items():
            out.update(_tensors(v, f"{prefix}/{k}"))
    return out


def test_train_rejects_bad_input(tmp_path, capsys):
    for steps in ("0", "-5", "many"):
        with pytest.raises(SystemExit) as exc:
            main(["train", "--scenario", str(TINY), "--steps", steps, "--out", str(tmp_path / "x")])
        assert exc.value.code == 2
    assert "expected a positive integer number of environment steps" in capsys.readouterr().err
    assert train(tmp_path / "none", 10, "--resume") == 2
    assert "nothing to resume" in capsys.readouterr().err
    assert train(tmp_path / "m", 10, *with_sets("no.such=1")) == 2
    assert "unknown key" in capsys.readouterr().err
    assert train(tmp_path / "m", 10, "--scenario", str(tmp_path / "missing.sumocfg")) == 2
    assert not (tmp_path / "m").exists(), "nothing is written before the input is valid"
    out = tmp_path / "r"
    assert train(out, 40, *with_sets(*SETS)) == 0
    assert train(out, 40, *with_sets(*SETS)) == 2
    assert "already holds a training run" in capsys.readouterr().err
    assert train(out, 80, "--resume", *with_sets("agents.action_penalty=0.5")) == 2
    assert "agents.action_penalty = 0.0, this command gives 0.5" in capsys.readouterr().err
    for bad, key in (("agents.residual_up_mps2=-0.5", "agents.residual_up_mps2"),
                     ("agents.shield_react_s=0", "agents.shield_react_s"),
                     ("agents.base_policy=ckpt:x.pt", "agents.base_policy")):
        assert train(tmp_path / "bad", 10, *with_sets(bad)) == 2
        err = capsys.readouterr().err
        assert key in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert train(tmp_path / "bad", 10, *with_sets("agents.base_policy=magic")) == 2
    assert "agents.base_policy: expected one of" in capsys.readouterr().err
    state = out / "checkpoints" / "step-0000000040" / "state.pt"
    state.write_bytes(state.read_bytes()[:1000])
    assert train(out, 80, "--resume") == 2
    err = capsys.readouterr().err
    assert "damaged checkpoint" in err and "Traceback" not in err


def test_trained_policy_runs_deterministically_in_its_action_mode(tmp_path):
    """``run --policy ckpt:`` applies the checkpoint's action settings over the run's, names its base policy in
    metrics.json, and two runs give the same metrics (no exploration noise)."""
    out = tmp_path / "t"
    assert train(out, 40, *with_sets(*SETS)) == 0
    metrics = []
    for k in range(2):
        run_dir = tmp_path / f"run{k}"
        code = main(["run", str(TINY), "--policy", f"ckpt:{out / 'policy.pt'}", "--duration", "1.5", "--out",
                     str(run_dir), "--set", "time.warmup_s=8", "--set", "agents.cav_action=direct", "--no-record",
                     "--quiet"])
        assert code == 0
        metrics.append(json.loads((run_dir / "metrics.json").read_text()))
    assert metrics[0]["cav_action"] == "residual" and metrics[0]["policy_base"] == "none"
    assert metrics[0]["residual_decisions"] > 0 and 0 <= metrics[0]["shield_clip_rate"] <= 1
    drop = ("wall_seconds",)
    assert {k: v for k, v in metrics[0].items() if k not in drop} == {k: v for k, v in metrics[1].items()
                                                                      if k not in drop}


def test_the_training_pool_gives_the_torchrl_environments_batches():
    """The pool reads the environment core directly (skipping TorchRL's step bookkeeping); its batches must equal
    ``IsacTorchEnv``'s for the same seed and actions."""
    import numpy as np
    from tensordict import TensorDict

    from agents.training.envpool import EnvPool
    from isac_cosim.config import load_config
    from isac_cosim.env.torchrl import IsacTorchEnv

    cfg = load_config(None, ["time.warmup_s=8", "time.duration_s=0.5"])
    rng = np.random.default_rng(0)
    env = IsacTorchEnv(TINY, cfg)
    lay = env.core.layout
    actions = [(rng.uniform(-1, 1, (lay.n_cav, lay.cav_act_dim)).astype(np.float32),
                rng.uniform(-1, 1, (lay.n_rsu, lay.rsu_act_dim)).astype(np.float32)) for _ in range(60)]
    try:
        env.set_seed(5)
        want = [env.reset()]
        for c, r in actions:
            td = TensorDict({"cav": TensorDict({"action": torch.from_numpy(c)}, [lay.n_cav]),
                             "rsu": TensorDict({"action": torch.from_numpy(r)}, [lay.n_rsu])}, [])
            want.append(env.step(td)["next"])
    finally:
        env.close()
    pool = EnvPool(TINY, cfg, 1, n_cav_slots=lay.n_cav)
    try:
        got = [pool.reset([5])] + [pool.step(torch.from_numpy(c)[None], torch.from_numpy(r)[None])
                                   for c, r in actions]
    finally:
        pool.close()
    assert bool(got[-1]["truncated"][0]), "the episode ends inside the window"
    pool_only = {("cav", "left"), ("cav", "risky"), ("cav", "clipped"), "closes_long"}
    for k, (g, w) in enumerate(zip(got, want)):
        for key in g.keys(True, True):
            if key in pool_only:
                continue
            ref = w.get(key)
            assert torch.equal(g.get(key)[0].reshape(ref.shape), ref), (k, key)
        if k and not bool(g["truncated"][0]):
            assert torch.equal(g.get(("cav", "left"))[0], w.get(("cav", "truncated"))), k


def test_the_committed_urban_training_state_warm_starts(tmp_path):
    """The training state committed with the reported checkpoint (no replay buffers, a few MB) loads into a new run
    of the same configuration on this machine (the warm restart across machines of MODEL 14/issue 18): the agent's
    actors equal the committed policy's, and the counters go on from it."""
    from agents.checkpoint import load_checkpoint
    from agents.training.trainer import Trainer, TrainSetup
    from isac_cosim.config import load_config
    from scenario_paths import REPO

    folder = REPO / "checkpoints" / "urban_4lane"
    state_file = folder / "residual.state.pt"
    assert state_file.stat().st_size < 8e6, "a few MB: no replay buffers"
    cfg = load_config(folder / "residual.config.yaml")
    setup = TrainSetup(REPO / "sumo_scenarios" / "urban_4lane" / "urban_4lane.sumocfg", cfg, None, tmp_path / "w",
                       10**7, "cpu", False, warm_start=state_file)
    tr = Trainer(setup)
    tr._warm_start(state_file)
    saved = torch.load(state_file, weights_only=False)
    assert tr.frames == saved["frames"] > 0 and not tr.in_episode
    policy = load_checkpoint(folder / "residual.pt")
    obs = torch.randn(7, tr.env_layout.cav_obs_dim)
    with torch.no_grad():
        want = torch.from_numpy(policy.act(obs.numpy(), torch.zeros(0, tr.env_layout.rsu_obs_dim).numpy())[0])
        got = tr.agent.actors["cav_long"](tr.agent._norm("cav", obs))
    torch.testing.assert_close(got, want)
