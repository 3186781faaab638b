"""The training loop on a pure-torch toy with a known optimum: it learns, resumes bit for bit, writes its files."""

from __future__ import annotations

import csv
import shutil
from pathlib import Path

import pytest
import torch
from tensordict import TensorDictBase

from agents.checkpoint import load_checkpoint
from agents.training.trainer import Trainer, TrainSetup
from gap_toy import GapToyPool, evaluate_gap
from isac_cosim.config import load_config
from isac_cosim.errors import UserError

torch.set_num_threads(1)

TOY = ["time.short_slots=2", "agents.hidden=[64,64]", "agents.lr_actor=1e-3", "agents.lr_critic=1e-3",
       "agents.gamma_long=0.9", "agents.target_update=soft", "agents.tau=0.02", "agents.critic_neighbours=1",
       "agents.noise_std_start=0.4", "agents.noise_std_end=0.1", "agents.noise_decay_steps=2000",
       "train.warmup_steps=256", "train.update_every=1", "train.long_updates=2", "train.log_every=400",
       "train.checkpoint_every=100000"]


def trainer(out: Path, steps: int, *sets: str, resume: bool = False, workers: int = 4) -> Trainer:
    cfg = load_config(None, [*TOY, *sets])
    return Trainer(TrainSetup(Path("gap_toy"), cfg, None, out, steps, "cpu", resume), pool=GapToyPool(workers))


def run(tr: Trainer) -> dict:
    try:
        tr.open()
        return tr.run()
    finally:
        tr.close()


def test_the_actor_learns_to_hold_the_gap_and_the_rsu_bandit(tmp_path):
    """From the initial actor to near the optimum: the gap error at the end of deterministic episodes falls by more
    than 4× (zero acceleration: ~9 m; a PD controller: 0.02 m) and the RSU actor approaches a = z/2 (γ = 0)."""
    tr = trainer(tmp_path / "toy", 1600)
    actor, rsu = tr.agent.actors["cav_long"], tr.agent.actors["rsu"]
    z = torch.linspace(-1, 1, 21).unsqueeze(-1)

    def rsu_error() -> float:
        with torch.no_grad():
            return float(((rsu(z) - z / 2) ** 2).mean())

    gap0, rsu0 = evaluate_gap(actor), rsu_error()
    zero = evaluate_gap(lambda o: torch.zeros(*o.shape[:-1], 1))
    run(tr)
    gap1, rsu1 = evaluate_gap(actor), rsu_error()
    assert gap1 < 0.25 * gap0 and gap1 < 0.25 * zero, (gap0, zero, gap1)
    assert rsu1 < 0.1 * rsu0, (rsu0, rsu1)
    with torch.no_grad():
        a0 = actor(torch.tensor([[x / 10, 0.0, 1.0] for x in (-8.0, -4.0, 4.0, 8.0)]))[:, 0]
    assert a0.sign().tolist() == [-1, -1, 1, 1], "at v = 0 accelerate iff too far behind the leader"
    ckpt = load_checkpoint(tmp_path / "toy" / "policy.pt")
    obs = torch.randn(5, 3)
    cav, _ = ckpt.act(obs.numpy(), torch.zeros(1, 1).numpy())
    with torch.no_grad():
        torch.testing.assert_close(torch.from_numpy(cav[:, :2]), actor(obs))
    assert ckpt.action["cav_action"] == "residual" and ckpt.meta["steps"] == 1600


def _state(out: Path) -> dict:
    latest = (out / "checkpoints" / "LATEST").read_text().strip()
    return torch.load(out / "checkpoints" / latest / "state.pt", weights_only=False)


def _assert_same(a, b, path: str = "") -> None:
    if isinstance(a, TensorDictBase):
        a, b = a.to_dict(), b.to_dict()
    if isinstance(a, dict):
        assert set(a) == set(b), path
        for k in a:
            _assert_same(a[k], b[k], f"{path}/{k}")
    elif torch.is_tensor(a):
        assert torch.equal(a, b), path
    elif isinstance(a, (list, tuple)):
        for k, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{path}[{k}]")
    else:
        assert a == b or (a != a and b != b), path


def test_resume_continues_bit_for_bit_mid_episode(tmp_path):
    """400 steps straight vs 200 (mid-episode: episodes are 40 iterations × 4 worlds = 160 steps) + resume to 400."""
    sets = ["train.warmup_steps=64", "train.log_every=40", "agents.normalize_observations=true", "agents.batch_size=64",
            "agents.normalize_rewards=true", "agents.twin_critics=true", "agents.target_noise=0.2",
            "agents.actor_delay=2", "agents.hidden=[16,16]", "train.update_every=2"]
    run(trainer(tmp_path / "a", 400, *sets))
    run(trainer(tmp_path / "b", 200, *sets))
    assert _state(tmp_path / "b")["in_episode"], "the first session stops inside an episode"
    run(trainer(tmp_path / "b", 400, *sets, resume=True))
    a, b = _state(tmp_path / "a"), _state(tmp_path / "b")
    for key in ("agent", "rng", "builder", "obs", "frames", "episode", "window", "ep_worker"):
        _assert_same(a[key], b[key], key)
    rows = [list(csv.DictReader(open(d / "curves.csv"))) for d in (tmp_path / "a", tmp_path / "b")]
    for ra, rb in zip(*rows):
        assert {k: v for k, v in ra.items() if k not in ("wall_s", "steps_per_s")} == \
            {k: v for k, v in rb.items() if k not in ("wall_s", "steps_per_s")}
    assert len(rows[0]) == len(rows[1]) == 10
    eps = [list(csv.DictReader(open(d / "episodes.csv"))) for d in (tmp_path / "a", tmp_path / "b")]
    assert eps[0] == eps[1] and len(eps[0]) == 2 * 4


def test_warmup_delays_updates_and_files_are_written(tmp_path):
    tr = trainer(tmp_path / "w", 120, "train.warmup_steps=100", "train.log_every=40", "train.checkpoint_every=80",
                 "agents.batch_size=64",
                 "agents.hidden=[8]", "train.keep_checkpoints=1")
    updates = []
    tr.open()
    try:
        tr.run(lambda s: updates.append((s["step"], tr.agent.learners["rsu"].updates)))
    finally:
        tr.close()
    assert all(u == 0 for step, u in updates if step < 100) and updates[-1][1] > 0
    out = tmp_path / "w"
    assert [p.name for p in (out / "checkpoints").glob("step-*")] == ["step-0000000120"], "keep_checkpoints=1"
    from mcap.reader import make_reader

    with open(out / "train.mcap", "rb") as f:
        topics = [c.topic for _, c, _ in make_reader(f).iter_messages()]
    assert topics.count("/train/progress") == 3 and "/train/episode" not in topics
    with pytest.raises(UserError, match="already holds a training run"):
        from agents.training.trainer import resolve

        resolve("x.sumocfg", None, [], None, str(out), 10, False, "cpu")


def test_a_checkpoint_before_any_transition_resumes(tmp_path):
    run(trainer(tmp_path / "e", 1, "agents.hidden=[8]", workers=1))
    state = _state(tmp_path / "e")
    assert state["buffer_sizes"] == {"cav_long": 0, "cav_long_rare": 0, "rsu": 0}
    assert len(state["builder"]["short_rows"]["rsu"]) == 1, "the RSU rows of the open long-term slot are saved"
    run(trainer(tmp_path / "e", 4, "agents.hidden=[8]", resume=True, workers=1))
    assert _state(tmp_path / "e")["frames"] == 4


def test_damaged_and_incompatible_checkpoints_are_refused(tmp_path):
    out = tmp_path / "r"
    run(trainer(out, 40, "train.warmup_steps=1000", "agents.hidden=[8]"))
    with pytest.raises(UserError, match="agents.hidden = \\[8\\], this run has \\[16\\]"):
        trainer(out, 80, "train.warmup_steps=1000", "agents.hidden=[16]", resume=True).open()
    state_file = out / "checkpoints" / "step-0000000040" / "state.pt"
    state = torch.load(state_file, weights_only=False)
    state["layout"]["cav_obs_dim"] = 99
    torch.save(state, state_file)
    with pytest.raises(UserError, match="checkpoint cav_obs_dim = 99, but the environment has 3"):
        trainer(out, 80, "train.warmup_steps=1000", "agents.hidden=[8]", resume=True).open()
    data = state_file.read_bytes()
    state_file.write_bytes(data[: len(data) // 2])
    with pytest.raises(UserError, match="damaged checkpoint"):
        trainer(out, 80, "train.warmup_steps=1000", "agents.hidden=[8]", resume=True).open()
    shutil.rmtree(out / "checkpoints" / "step-0000000040")
    with pytest.raises(UserError, match="checkpoint not found"):
        trainer(out, 80, "train.warmup_steps=1000", "agents.hidden=[8]", resume=True).open()


def test_memory_mapped_buffers_train_and_resume_like_in_memory_ones(tmp_path):
    sets = ["train.warmup_steps=32", "train.log_every=40", "agents.hidden=[8]", "train.update_every=4",
            "agents.batch_size=32"]
    run(trainer(tmp_path / "mem", 120, *sets))
    run(trainer(tmp_path / "map", 80, *sets, "train.buffer_storage=memmap"))
    assert any((tmp_path / "map" / "buffers").rglob("*.memmap")), "transitions live in OUT/buffers"
    run(trainer(tmp_path / "map", 120, *sets, "train.buffer_storage=memmap", resume=True))
    a, b = _state(tmp_path / "mem"), _state(tmp_path / "map")
    _assert_same(a["agent"]["actors"], b["agent"]["actors"], "actors")
    _assert_same(a["rng"], b["rng"], "rng")


def test_warm_start_from_a_state_without_buffers_continues_training(tmp_path):
    """A committed training state (networks, optimisers, normalisers, counters; no replay buffers) starts a new run
    directory on another machine: the agent is restored exactly, the counters go on from it, the buffers start empty,
    the episode that was running is abandoned, and training continues."""
    import json

    sets = ["train.warmup_steps=64", "agents.hidden=[16,16]", "agents.batch_size=32", "train.save_buffers=false"]
    run(trainer(tmp_path / "first", 200, *sets))
    state_file = tmp_path / "first" / "checkpoints" / "step-0000000200" / "state.pt"
    assert not (state_file.parent / "buffers").exists(), "no replay buffers in the state"
    saved = torch.load(state_file, weights_only=False)
    tr = trainer(tmp_path / "second", 400, *sets, "train.log_every=80")
    tr.setup = TrainSetup(**{**tr.setup.__dict__, "warm_start": state_file})
    tr.open()
    try:
        _assert_same(tr.agent.state_dict()["actors"], saved["agent"]["actors"], "actors")
        _assert_same(tr.agent.state_dict()["learners"]["cav_long"]["critic_opt"],
                     saved["agent"]["learners"]["cav_long"]["critic_opt"], "optimiser")
        assert tr.frames == 200 and tr.episode == saved["episode"] + 1 and not tr.in_episode
        assert len(tr.agent.learners["cav_long"]) == 0, "the buffers start empty"
        updates0 = tr.agent.learners["cav_long"].updates
        tr.run()
        assert tr.frames == 400 and tr.agent.learners["cav_long"].updates > updates0
    finally:
        tr.close()
    man = json.loads((tmp_path / "second" / "manifest.json").read_text())
    assert man["warm_start"]["at_step"] == 200
    with pytest.raises(UserError, match="agents.hidden"):
        bad = trainer(tmp_path / "third", 400, *sets, "agents.hidden=[8]")
        bad.setup = TrainSetup(**{**bad.setup.__dict__, "warm_start": state_file})
        bad.open()
