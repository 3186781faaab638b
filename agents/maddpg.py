"""Two-time-scale multi-agent DDPG (paper Section V, Algorithm 1) from TorchRL parts.

Agents and learners. Both groups act with deterministic actors shared by all agents of the group (CAVs are
homogeneous; parameter sharing), each on its own observation, so execution is decentralised. The policy of a CAV
has two parts, one per time scale, as in the paper (π_j = [μ_{j,0}, …, μ_{j,T−1}]): a long-term actor for (u, α),
applied on the first short-term slot of each long-term slot, and a short-term actor for the C request scores. The
RSUs' actor sets the beams in every short-term slot. Each part is one :class:`Learner`:

* ``cav_long``: (a₀, a₁) → (u, α); one transition per long-term slot Δ, whose reward is the mean of its T slot
  rewards (eq. U-v); γ = ``agents.gamma_long`` (0.95); buffer ``agents.buffer_long`` (10⁴);
* ``cav_short``: the C request scores; one transition per short-term slot δ; γ = ``agents.gamma_short`` (0);
  buffer ``agents.buffer_short``;
* ``rsu``: the 2·S beam offsets and power shares; one transition per short-term slot; γ = ``agents.gamma_short``;
  buffer ``agents.buffer_short``.

Critics. The paper's critics are fully centralised (every agent's observation and action). That input grows as
N·(d + a) (9 300 features at N = 100) and its cost as O(N²) per update; at the paper's 300 CAVs it needs a
joint-transition buffer of 50–124 GB (prototype study). Here a CAV's critic sees its own observation and action
and those of its K nearest CAVs (``agents.critic_neighbours``, chosen by position at the start of the long-term
slot, with their relative positions): the interactions that decide a CAV's TTC are with the vehicles around it,
the input size (1 + K)(3 + d + a) does not depend on N, and an update costs O(K) per sampled agent. Each agent gets
its own Q-value for its own reward (TorchRL's tutorial critic, ``MultiAgentMLP(centralized=True,
share_params=True)``, gives all agents of a group one value). The RSU critic sees all RSUs (R = 4 in the paper).
See :mod:`agents.networks` for the tensors.

Transitions are stored per agent, with their context rows, in one ``TensorDictReplayBuffer`` per learner, so the
paper's sizes fit: a short-term CAV transition at d = 83, a = 8, K = 4 is (1 + K)(3 + d + a)·4 B ≈ 1.9 kB, 10⁶ of
them 1.9 GB (:func:`transition_bytes` gives the figure for any layout). Only agents alive at time t are stored, so
the losses need no agent mask: free slots never reach a buffer, and absent context agents are zeroed.

Losses. TorchRL's :class:`~torchrl.objectives.DDPGLoss` (TD(0) target r + γ(1 − terminated)Q'(s', μ'(s')); with
γ = 0 the target is the reward itself, :class:`ImmediateReward`, so no next state is stored or evaluated), or
:class:`~torchrl.objectives.TD3Loss` when twin critics or target smoothing are on (bootstrapped learners only).
Variant: the actor loss proposes actions for the agent *and* its context agents from the current shared policy
(as TorchRL's MADDPG recipe does for all agents), but the critic detaches the context agents' actions, so the
gradient is MADDPG's ∇_{a_i}Q_i. Target networks: ``SoftUpdate`` (τ) or ``HardUpdate`` (every
``agents.target_update_every`` updates, the paper's table). Exploration: ``AdditiveGaussianModule`` with a linear
decay. Optimisers: ``Adam(fused=True)``.

Learning aids (each an ``agents.*`` switch): twin critics, target smoothing, delayed actor updates, critic
warm-up, reward normalisation, observation normalisation (``train.warmup_steps`` delays the first update) and a
penalty on the actor's pre-tanh outputs (``action_penalty``). The last one exists because on urban_4lane every
actor head saturated at ±1 within 20 000 steps without it (docs/training.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import Bounded, LazyMemmapStorage, LazyTensorStorage, TensorDictReplayBuffer
from torchrl.data.replay_buffers import RandomSampler
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import DDPGLoss, HardUpdate, SoftUpdate, TD3Loss, ValueEstimators
from torchrl.objectives.value import TD0Estimator

from agents.networks import CONTEXT_CHANNELS, ContextActor, ContextCritic, RunningNorm, actor_mlp
from isac_cosim.config import AgentsConfig
from isac_cosim.errors import ConfigError

LONG_ACTION_DIM = 2
"""(a₀, a₁): the CAV's (u, α) part of the action (``env/core.py``); columns 2: are the request scores."""


class ImmediateReward(TD0Estimator):
    """The TD target of a learner with γ = 0: y = r. (TD(0) with γ = 0 gives the same value but evaluates the target
    networks on a next state first; this skips that, so γ = 0 transitions carry no next state.)"""

    def value_estimate(self, tensordict, target_params=None, next_value=None, **kwargs):  # noqa: ANN001, ANN201
        return tensordict.get(("next", self.tensor_keys.reward))


@dataclass(frozen=True)
class LearnerSpec:
    """One learner: which group it belongs to, its vector sizes and its time scale."""

    name: str
    group: str
    obs_dim: int
    act_dim: int
    n_rows: int
    """1 + context agents per sample."""
    gamma: float
    capacity: int
    horizon: int
    """Environment steps per transition (T for the long-term learner, else 1)."""

    @property
    def bootstrapped(self) -> bool:
        return self.gamma > 0.0


def transition_bytes(spec: LearnerSpec) -> int:
    """Bytes of one stored transition (float32 tensors and the flags)."""
    row = spec.n_rows * (CONTEXT_CHANNELS + spec.obs_dim)
    floats = row + spec.n_rows * spec.act_dim + 1
    if spec.bootstrapped:
        floats += row
    return 4 * floats + 2


class Learner:
    """Actor, critic, loss, target updater, optimisers and replay buffer of one time scale of one group."""

    def __init__(self, spec: LearnerSpec, actor_net: nn.Module, cfg: AgentsConfig, device: torch.device,
                 scratch_dir: str | None = None) -> None:
        self.spec, self.cfg, self.device = spec, cfg, device
        self.actor_net = actor_net
        actor = TensorDictModule(ContextActor(actor_net), in_keys=["observation"], out_keys=["action"])
        critic = TensorDictModule(ContextCritic(spec.n_rows, spec.obs_dim, spec.act_dim, cfg.hidden).to(device),
                                  in_keys=["observation", "action"], out_keys=["state_action_value"])
        self.critic_in_features = critic.module.in_features
        self.td3 = spec.bootstrapped and (cfg.twin_critics or cfg.target_noise > 0.0)
        if self.td3:
            loss = TD3Loss(actor, critic, bounds=(-1.0, 1.0), num_qvalue_nets=2 if cfg.twin_critics else 1,
                           policy_noise=cfg.target_noise, noise_clip=cfg.target_noise_clip, loss_function="l2",
                           delay_actor=True, delay_qvalue=True)
            loss.make_value_estimator(ValueEstimators.TD0, gamma=spec.gamma)
            critic_params = loss.qvalue_network_params
            self._value_loss, self._actor_loss = loss.value_loss, loss.actor_loss
            self._value_key = "loss_qvalue"
        else:
            loss = DDPGLoss(actor, critic, loss_function="l2", delay_actor=spec.bootstrapped,
                            delay_value=spec.bootstrapped)
            if spec.bootstrapped:
                loss.make_value_estimator(ValueEstimators.TD0, gamma=spec.gamma)
            else:
                loss.make_value_estimator(ImmediateReward(gamma=0.0, value_network=None))
            critic_params = loss.value_network_params
            self._value_loss, self._actor_loss = loss.loss_value, loss.loss_actor
        loss.set_keys(priority=f"td_error_{spec.name}")
        self.loss = loss.to(device)
        self.target: SoftUpdate | HardUpdate | None = None
        if spec.bootstrapped:
            self.target = (SoftUpdate(loss, tau=cfg.tau) if cfg.target_update == "soft"
                           else HardUpdate(loss, value_network_update_interval=cfg.target_update_every))
        fused = {"fused": True} if device.type in ("cpu", "cuda") else {}
        self.actor_opt = torch.optim.Adam(actor_net.parameters(), lr=cfg.lr_actor, **fused)
        self.critic_opt = torch.optim.Adam(list(critic_params.values(True, True)), lr=cfg.lr_critic, **fused)
        storage = (LazyMemmapStorage(spec.capacity, scratch_dir=f"{scratch_dir}/{spec.name}", device="cpu")
                   if scratch_dir else LazyTensorStorage(spec.capacity, device="cpu"))
        self.buffer = TensorDictReplayBuffer(storage=storage, sampler=RandomSampler(), batch_size=cfg.batch_size)
        self.reward_norm = RunningNorm(1).to(device)
        self._staged, self._n_staged = [], 0
        self.updates = 0
        self.actor_updates = 0
        self.last: dict[str, float] = {}

    # ------------------------------------------------------------------------------------------ data
    def add(self, transitions: TensorDict) -> None:
        """Store per-agent transitions (n,) and update the reward statistics. Insertions are staged and written in
        batches (``TensorDictReplayBuffer.extend`` costs ~1 ms a call); everything that reads the buffer flushes."""
        if transitions.batch_size[0] == 0:
            return
        self._staged.append(transitions)
        self._n_staged += transitions.batch_size[0]
        if self.cfg.normalize_rewards:
            self.reward_norm.update(transitions.get(("next", "reward")).to(self.device))
        if len(self._staged) >= 16:
            self.flush()

    def flush(self) -> None:
        """Write the staged transitions into the replay buffer."""
        if self._staged:
            self.buffer.extend(torch.cat(self._staged) if len(self._staged) > 1 else self._staged[0])
            self._staged, self._n_staged = [], 0

    _staged: list = []
    _n_staged = 0

    def __len__(self) -> int:
        return len(self.buffer) + self._n_staged

    # ------------------------------------------------------------------------------------------ update
    def prepare(self, batch: TensorDict, obs_norm: RunningNorm | None) -> TensorDict:
        """The sampled batch on the device, with normalised observations and rewards when switched on."""
        batch = batch.to(self.device)
        if obs_norm is not None:
            for key in ("observation", ("next", "observation")):
                if key in batch.keys(True):
                    x = batch.get(key)
                    batch.set(key, torch.cat([x[..., :CONTEXT_CHANNELS],
                                              obs_norm.normalize(x[..., CONTEXT_CHANNELS:])], dim=-1))
        if self.cfg.normalize_rewards:
            batch.set(("next", "reward"), self.reward_norm.normalize(batch.get(("next", "reward")), center=False))
        return batch

    def update(self, obs_norm: RunningNorm | None = None) -> dict[str, float]:
        """One minibatch update: critic, then (delayed, after the critic warm-up) actor, then target networks."""
        self.flush()
        batch = self.prepare(self.buffer.sample(), obs_norm)
        value_loss, meta = self._value_loss(batch)
        self.critic_opt.zero_grad(set_to_none=True)
        value_loss.backward()
        self.critic_opt.step()
        self.updates += 1
        out = {"loss_value": float(value_loss.detach()), "q": float(meta["pred_value"].detach().mean())}
        if self.updates > self.cfg.critic_warmup_updates and self.updates % self.cfg.actor_delay == 0:
            actor_loss, _ = self._actor_loss(batch)
            if self.cfg.action_penalty > 0.0:
                actor_loss = actor_loss + self.cfg.action_penalty * self.pre_activation(batch).pow(2).mean()
            self.actor_opt.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_opt.step()
            self.actor_updates += 1
            out["loss_actor"] = float(actor_loss.detach())
        if self.target is not None:
            self.target.step()
        self.last.update(out)
        return out

    def pre_activation(self, batch: TensorDict) -> torch.Tensor:
        """z, the actor's output before its tanh (a = tanh z), for the agent's own row: (B, a). The actor is
        :func:`agents.networks.actor_mlp`, a ``Sequential`` that ends with ``Tanh``."""
        return self.actor_net[:-1](batch.get("observation")[..., 0, CONTEXT_CHANNELS:])

    # ------------------------------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Everything but the buffer contents (saved separately with ``buffer.dumps``; flushed first)."""
        self.flush()
        return {"loss": self.loss.state_dict(), "actor_opt": self.actor_opt.state_dict(),
                "critic_opt": self.critic_opt.state_dict(), "reward_norm": self.reward_norm.state_dict(),
                "updates": self.updates, "actor_updates": self.actor_updates, "last": dict(self.last),
                "hard_counter": getattr(self.target, "counter", None)}

    def load_state_dict(self, state: dict) -> None:
        self.loss.load_state_dict(state["loss"])
        self.actor_opt.load_state_dict(state["actor_opt"])
        self.critic_opt.load_state_dict(state["critic_opt"])
        self.reward_norm.load_state_dict(state["reward_norm"])
        self.updates, self.actor_updates = int(state["updates"]), int(state["actor_updates"])
        self.last = dict(state["last"])
        if isinstance(self.target, HardUpdate) and state.get("hard_counter") is not None:
            self.target.counter = int(state["hard_counter"])


@dataclass(frozen=True)
class AgentLayout:
    """The sizes the agent is built for (from ``env.core.layout``) and the context sizes."""

    n_cav: int
    n_rsu: int
    cav_obs_dim: int
    cav_act_dim: int
    rsu_obs_dim: int
    rsu_act_dim: int
    n_neighbours: int
    n_short: int

    @classmethod
    def of(cls, layout, cfg: AgentsConfig, n_short: int) -> "AgentLayout":  # noqa: ANN001 - env.core.Layout
        return cls(layout.n_cav, layout.n_rsu, layout.cav_obs_dim, layout.cav_act_dim, layout.rsu_obs_dim,
                   layout.rsu_act_dim, cfg.critic_neighbours, n_short)


class Maddpg:
    """The CAV and RSU agents: actors, exploration, normalisers and the three learners (module docstring)."""

    def __init__(self, lay: AgentLayout, cfg: AgentsConfig, device: str | torch.device = "cpu",
                 scratch_dir: str | None = None) -> None:
        if cfg.noise_std_end > cfg.noise_std_start:
            raise ConfigError(f"agents.noise_std_end: expected ≤ agents.noise_std_start ({cfg.noise_std_start}), "
                              f"got {cfg.noise_std_end}")
        self.lay, self.cfg = lay, cfg
        self.device = torch.device(device)
        n_req = lay.cav_act_dim - LONG_ACTION_DIM
        hidden = list(cfg.hidden)
        self.actors: dict[str, nn.Module] = {
            "cav_long": actor_mlp(lay.cav_obs_dim, LONG_ACTION_DIM, hidden).to(self.device),
            "cav_short": actor_mlp(lay.cav_obs_dim, n_req, hidden).to(self.device)}
        specs = [LearnerSpec("cav_long", "cav", lay.cav_obs_dim, LONG_ACTION_DIM, 1 + lay.n_neighbours,
                             cfg.gamma_long, cfg.buffer_long, lay.n_short),
                 LearnerSpec("cav_short", "cav", lay.cav_obs_dim, n_req, 1 + lay.n_neighbours, cfg.gamma_short,
                             cfg.buffer_short, 1)]
        if lay.n_rsu:
            self.actors["rsu"] = actor_mlp(lay.rsu_obs_dim, lay.rsu_act_dim, hidden).to(self.device)
            specs.append(LearnerSpec("rsu", "rsu", lay.rsu_obs_dim, lay.rsu_act_dim, lay.n_rsu, cfg.gamma_short,
                                     cfg.buffer_short, 1))
        self.learners = {s.name: Learner(s, self.actors[s.name], cfg, self.device, scratch_dir) for s in specs}
        self.obs_norm = {"cav": RunningNorm(lay.cav_obs_dim).to(self.device),
                         "rsu": RunningNorm(lay.rsu_obs_dim).to(self.device)}
        decay = {"sigma_init": float(cfg.noise_std_start), "sigma_end": float(cfg.noise_std_end),
                 "annealing_num_steps": int(cfg.noise_decay_steps)}
        widths = {"cav": lay.cav_act_dim, "rsu": lay.rsu_act_dim}
        self.noise = {group: AdditiveGaussianModule(spec=Bounded(-1.0, 1.0, (widths[group],), device=self.device),
                                                    action_key="action", device=self.device, **decay)
                      for group in (("cav", "rsu") if lay.n_rsu else ("cav",))}

    # ------------------------------------------------------------------------------------------ acting
    def _norm(self, group: str, x: torch.Tensor) -> torch.Tensor:
        return self.obs_norm[group].normalize(x) if self.cfg.normalize_observations else x

    @torch.no_grad()
    def observe(self, cav_obs: torch.Tensor, cav_mask: torch.Tensor, rsu_obs: torch.Tensor) -> None:
        """Add the live agents' observations to the running statistics (observation normalisation)."""
        if self.cfg.normalize_observations:
            self.obs_norm["cav"].update(cav_obs[cav_mask].to(self.device))
            if self.lay.n_rsu:
                self.obs_norm["rsu"].update(rsu_obs.reshape(-1, rsu_obs.shape[-1]).to(self.device))

    @torch.no_grad()
    def act(self, cav_obs: torch.Tensor, cav_mask: torch.Tensor, rsu_obs: torch.Tensor, phase_long: bool,
            explore: bool) -> tuple[torch.Tensor, torch.Tensor]:
        """Actions of every slot: (W, N, d), (W, N) bool, (W, R, e) → (W, N, 2 + C), (W, R, 2·S) in [−1, 1].

        The actors run on live CAV slots only (free slots get 0; the environment ignores them); the long-term actor
        only when ``phase_long`` (elsewhere its columns are 0 plus noise: the environment applies (u, α) on that
        phase only). ``explore`` adds the decaying Gaussian noise, one ``AdditiveGaussianModule`` per group, drawn
        for every slot, so the random stream does not depend on which slots are alive."""
        dev = self.device
        w, n = cav_mask.shape
        x = self._norm("cav", cav_obs.to(dev))
        live = cav_mask.to(dev)
        cav = torch.zeros(w, n, self.lay.cav_act_dim, device=dev)
        x_live = x[live]
        if phase_long:
            cav[..., :LONG_ACTION_DIM][live] = self.actors["cav_long"](x_live)
        cav[..., LONG_ACTION_DIM:][live] = self.actors["cav_short"](x_live)
        if explore:
            cav = self._explore("cav", cav)
        if self.lay.n_rsu:
            rsu = self.actors["rsu"](self._norm("rsu", rsu_obs.to(dev)))
            if explore:
                rsu = self._explore("rsu", rsu)
        else:
            rsu = torch.zeros(w, 0, self.lay.rsu_act_dim, device=dev)
        return cav.cpu(), rsu.cpu()

    def _explore(self, group: str, action: torch.Tensor) -> torch.Tensor:
        td = TensorDict({"action": action}, batch_size=action.shape[:-1])
        return self.noise[group](td).get("action")

    def step_noise(self) -> None:
        """Advance the exploration-noise decay by one iteration."""
        for module in self.noise.values():
            module.step(1)

    @property
    def noise_std(self) -> float:
        return float(self.noise["cav"].sigma)

    # ------------------------------------------------------------------------------------------ learning
    def update(self, names: list[str]) -> dict[str, dict[str, float]]:
        """One update of each named learner whose buffer holds a minibatch."""
        out = {}
        for name in names:
            learner = self.learners[name]
            if len(learner) >= self.cfg.batch_size:
                norm = self.obs_norm[learner.spec.group] if self.cfg.normalize_observations else None
                out[name] = learner.update(norm)
        return out

    def pre_activation(self, batch: TensorDict) -> torch.Tensor:
        """z, the actor's output before its tanh (a = tanh z), for the agent's own row: (B, a). The actor is
        :func:`agents.networks.actor_mlp`, a ``Sequential`` that ends with ``Tanh``."""
        return self.actor_net[:-1](batch.get("observation")[..., 0, CONTEXT_CHANNELS:])

    # ------------------------------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        return {"actors": {k: v.state_dict() for k, v in self.actors.items()},
                "learners": {k: v.state_dict() for k, v in self.learners.items()},
                "obs_norm": {k: v.state_dict() for k, v in self.obs_norm.items()},
                "noise": {k: v.state_dict() for k, v in self.noise.items()}}

    def load_state_dict(self, state: dict) -> None:
        for key, part in (("actors", self.actors), ("obs_norm", self.obs_norm), ("noise", self.noise)):
            for name, module in part.items():
                module.load_state_dict(state[key][name])
        for name, learner in self.learners.items():
            learner.load_state_dict(state["learners"][name])

    def policy_heads(self) -> dict:
        """What an evaluation checkpoint needs: the actors' hidden sizes and weights, and the observation
        normalisation (None when off)."""
        hidden = list(self.cfg.hidden)
        cpu = {k: {n: t.detach().cpu().clone() for n, t in v.state_dict().items()} for k, v in self.actors.items()}
        norm = None
        if self.cfg.normalize_observations:
            norm = {}
            for group in ("cav", "rsu"):
                loc, scale = self.obs_norm[group].loc_scale()
                norm[group] = {"loc": loc.cpu().clone(), "scale": scale.cpu().clone()}
        return {"hidden": hidden, "cav": [cpu["cav_long"], cpu["cav_short"]],
                "rsu": [cpu["rsu"]] if "rsu" in cpu else [], "obs_norm": norm}


# ---------------------------------------------------------------------------------------------- transitions
def nearest_neighbours(pos_m: torch.Tensor, alive: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Each slot's k nearest live other slots: (W, N, 2), (W, N) → indices (W, N, k), valid (W, N, k).

    Rows with fewer than k live others are padded with invalid entries (index 0), so the context size is always k.
    O(N²) distances on 2-D points per long-term slot (cheap next to the critic's O(N·K) cost per update)."""
    w, n, _ = pos_m.shape
    if k == 0:
        return torch.zeros(w, n, 0, dtype=torch.long), torch.zeros(w, n, 0, dtype=torch.bool)
    d = torch.cdist(pos_m.double(), pos_m.double())
    eye = torch.eye(n, dtype=torch.bool).expand(w, n, n)
    d = d.masked_fill(eye | ~alive[:, None, :], math.inf)
    kk = min(k, n)
    dist, idx = torch.topk(d, kk, dim=-1, largest=False)
    valid = torch.isfinite(dist)
    idx = idx.masked_fill(~valid, 0)
    if kk < k:
        idx = torch.cat([idx, torch.zeros(w, n, k - kk, dtype=torch.long)], dim=-1)
        valid = torch.cat([valid, torch.zeros(w, n, k - kk, dtype=torch.bool)], dim=-1)
    return idx, valid


def context_rows(obs: torch.Tensor, pos_m: torch.Tensor | None, world: torch.Tensor, rows: torch.Tensor,
                 valid: torch.Tensor) -> torch.Tensor:
    """The (n, R, 3 + d) context tensors (:mod:`agents.networks`) of n agents: ``world`` (n,) and ``rows`` (n, R)
    (row 0 = the agent itself) index observations (W, N, d) and positions (W, N, 2) or None (no geometry)."""
    w = world[:, None]
    feats = obs[w, rows]
    if pos_m is None:
        rel = torch.zeros(*rows.shape, 2)
    else:
        p = pos_m[w, rows]
        rel = (p - p[:, :1, :]) / 100.0
    v = valid.to(obs.dtype).unsqueeze(-1)
    return torch.cat([v, rel * v, feats * v], dim=-1)


def context_tensor(obs: torch.Tensor, pos_m: torch.Tensor | None, idx: torch.Tensor,
                   valid: torch.Tensor) -> torch.Tensor:
    """:func:`context_rows` for every agent: idx (W, M, R), valid (W, M, R) → (W, M, R, 3 + d)."""
    w, m, r = idx.shape
    world = torch.arange(w).repeat_interleave(m)
    out = context_rows(obs, pos_m, world, idx.reshape(w * m, r), valid.reshape(w * m, r))
    return out.reshape(w, m, r, -1)


@dataclass
class _Pending:
    """Transitions opened at time t for the n agents live then, waiting for their reward sum and next state."""

    obs: torch.Tensor
    """(n, R, 3 + d) context at t."""
    action: torch.Tensor
    """(n, R, a) actions of the rows at t."""
    world: torch.Tensor
    """(n,) worker of each agent."""
    rows: torch.Tensor
    """(n, R) slots of the agent (column 0) and its context agents, to gather the next state."""
    reward: torch.Tensor
    """(n,) reward sum so far."""
    steps: int = 0


class TransitionBuilder:
    """Turns environment steps into per-agent transitions for each learner (two time scales, Algorithm 1).

    Per iteration: :meth:`begin` with the observation and the actions sent, then :meth:`end` with the step's
    result, which returns ``{learner: TensorDict (n,)}`` of completed transitions. A long-term transition opens on
    the ``phase_long`` step, sums the rewards of the T slots and closes on the next ``phase_long`` observation;
    its reward is the mean (eq. U-v), ``terminated`` marks CAVs that arrived in the slot. Bootstrapped transitions
    still open when the episode is truncated are dropped (their next state does not exist). Only agents live at
    t are gathered (work O(n_live·K) per step).
    """

    def __init__(self, agent: Maddpg) -> None:
        self.agent = agent
        self.lay = agent.lay
        self.specs = {name: learner.spec for name, learner in agent.learners.items()}
        self.reset()

    def reset(self) -> None:
        self.pending: dict[str, _Pending] = {}
        self.cav_idx: torch.Tensor | None = None
        self.cav_valid: torch.Tensor | None = None

    def set_context(self, cav_pos: torch.Tensor, cav_mask: torch.Tensor) -> None:
        """Choose each CAV's K nearest neighbours (at the start of a long-term slot)."""
        w, n = cav_mask.shape
        nbr, ok = nearest_neighbours(cav_pos, cav_mask, self.lay.n_neighbours)
        own = torch.arange(n).expand(w, n).unsqueeze(-1)
        self.cav_idx = torch.cat([own, nbr], dim=-1)
        self.cav_valid = torch.cat([torch.ones(w, n, 1, dtype=torch.bool), ok & cav_mask.unsqueeze(-1)], dim=-1)

    def begin(self, obs: TensorDict, cav_action: torch.Tensor, rsu_action: torch.Tensor, phase_long: bool,
              active: torch.Tensor) -> None:
        """Open the transitions of this step. ``active`` (W,) bool: workers whose episode is still running."""
        if self.cav_idx is None:
            self.set_context(obs["cav", "position"], obs["cav", "mask"])
        cav_world, cav_slot = torch.nonzero(obs["cav", "mask"] & active[:, None], as_tuple=True)
        cav_rows = self.cav_idx[cav_world, cav_slot]
        cav_valid = self.cav_valid[cav_world, cav_slot]
        cav_ctx = None
        for name, spec in self.specs.items():
            if name == "cav_long" and not phase_long:
                continue
            if spec.group == "cav":
                if cav_ctx is None:
                    cav_ctx = context_rows(obs["cav", "observation"], obs["cav", "position"], cav_world, cav_rows,
                                           cav_valid)
                cols = slice(0, LONG_ACTION_DIM) if name == "cav_long" else slice(LONG_ACTION_DIM, None)
                act = cav_action[..., cols][cav_world[:, None], cav_rows] * cav_valid.unsqueeze(-1)
                self.pending[name] = _Pending(cav_ctx, act, cav_world, cav_rows, torch.zeros(cav_world.shape[0]))
            else:
                r = self.lay.n_rsu
                world = torch.nonzero(active, as_tuple=True)[0].repeat_interleave(r)
                rows = ((torch.arange(r)[:, None] + torch.arange(r)[None, :]) % r).repeat(world.shape[0] // r, 1) \
                    if world.numel() else torch.zeros(0, r, dtype=torch.long)
                valid = torch.ones(rows.shape, dtype=torch.bool)
                ctx = context_rows(obs["rsu", "observation"], None, world, rows, valid)
                self.pending[name] = _Pending(ctx, rsu_action[world[:, None], rows], world, rows,
                                              torch.zeros(world.shape[0]))

    def end(self, nxt: TensorDict, truncated: torch.Tensor) -> dict[str, TensorDict]:
        """Add the step's rewards; close the transitions whose horizon is reached. ``truncated`` (W,) bool."""
        out: dict[str, TensorDict] = {}
        for name in list(self.pending):
            spec, p = self.specs[name], self.pending[name]
            own = p.rows[:, 0]
            p.reward += nxt[spec.group, "reward"][p.world, own, 0]
            p.steps += 1
            if p.steps < spec.horizon:
                continue
            del self.pending[name]
            keep = ~truncated[p.world] if spec.bootstrapped else None
            if keep is not None and bool(keep.all()):
                keep = None

            def sel(x: torch.Tensor, keep: torch.Tensor | None = keep) -> torch.Tensor:
                return x if keep is None else x[keep]

            if spec.group == "cav":
                term = sel(nxt["cav", "terminated"][p.world, own, 0]).unsqueeze(-1)
            else:
                term = torch.zeros(p.world.shape[0] if keep is None else int(keep.sum()), 1, dtype=torch.bool)
            data = {"observation": sel(p.obs), "action": sel(p.action),
                    ("next", "reward"): (sel(p.reward) / spec.horizon).unsqueeze(-1),
                    ("next", "terminated"): term, ("next", "done"): term.clone()}
            if spec.bootstrapped:
                data[("next", "observation")] = sel(self._next_context(spec, nxt, p))
            out[name] = TensorDict(data, batch_size=[term.shape[0]])
        if bool(nxt["phase_long"].any()):
            self.set_context(nxt["cav", "position"], nxt["cav", "mask"])
        return out

    def _next_context(self, spec: LearnerSpec, nxt: TensorDict, p: _Pending) -> torch.Tensor:
        if spec.group == "cav":
            valid = nxt["cav", "mask"][p.world[:, None], p.rows]
            valid[:, 0] = True
            return context_rows(nxt["cav", "observation"], nxt["cav", "position"], p.world, p.rows, valid)
        ones = torch.ones(p.rows.shape, dtype=torch.bool)
        return context_rows(nxt["rsu", "observation"], None, p.world, p.rows, ones)

    def pre_activation(self, batch: TensorDict) -> torch.Tensor:
        """z, the actor's output before its tanh (a = tanh z), for the agent's own row: (B, a). The actor is
        :func:`agents.networks.actor_mlp`, a ``Sequential`` that ends with ``Tanh``."""
        return self.actor_net[:-1](batch.get("observation")[..., 0, CONTEXT_CHANNELS:])

    # ------------------------------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        return {"pending": {k: vars(v).copy() for k, v in self.pending.items()}, "cav_idx": self.cav_idx,
                "cav_valid": self.cav_valid}

    def load_state_dict(self, state: dict) -> None:
        self.pending = {k: _Pending(**v) for k, v in state["pending"].items()}
        self.cav_idx, self.cav_valid = state["cav_idx"], state["cav_valid"]
