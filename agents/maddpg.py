"""Two-time-scale multi-agent DDPG (paper Section V, Algorithm 1; the learning problem of MODEL 14) from TorchRL
parts.

Agents and learners. Both groups act with deterministic actors shared by all agents of the group (CAVs are
homogeneous; parameter sharing), each on its own observation, so execution is decentralised. Each actor is a
*residual* on a base heuristic (``agents.base_policy``, MODEL 14.2): its last layer starts at zero, so an untrained
policy outputs a = 0 and the environment then reproduces the base exactly. Learners:

* ``cav_long``: (a₀, a₁), the shielded acceleration residual (and the steering residual, when switched on), one
  transition per CAV per long-term slot Δ; the reward is computed on the truth at τ + 1, after SUMO executed the
  action (MODEL 14.1, ``env/rewards.py``); the stored action is the *executed* (shielded) one; a collision
  terminates the transition, leaving the network truncates it (no transition: there is no state at τ + 1);
  γ = ``agents.gamma_long``; a stratified replay (``agents.buffer_long`` plus ``agents.buffer_rare`` for the rare
  transitions: a risk, rear-risk or collision term below zero, or the emergency rule firing;
  ``agents.rare_fraction`` of each minibatch comes from the rare buffer);
* ``rsu``: the 2·S beam offsets and power shares (a residual on the base's radio plan, MODEL 14.5); one
  transition per short-term slot; γ = ``agents.gamma_short``; buffer ``agents.buffer_short``.

* ``cav_req`` (``agents.request_learner: ddpg``, MODEL 14.4): the C request residuals on the base priority of
  ``agents.request_base`` (``env/requests.py``), one transition per CAV per long-term slot, opened on the ``long``
  phase with the CAV's own observation (no context CAVs), its reward the decision improvement at the next decision
  (``("cav", "request_reward")``, set on the step that closes the slot); γ = 0 (a contextual bandit with a learned
  critic, :class:`ImmediateReward`), buffer ``agents.buffer_short``, Gaussian exploration noise.

Critics. The paper's critics are fully centralised (every agent's observation and action). That input grows as
N·(d + a) and its cost as O(N²) per update. Here a CAV's critic sees its own observation and action and those of
its K nearest CAVs (``agents.critic_neighbours``, default 0, chosen by position at the start of the long-term slot,
with their relative positions): the input size (1 + K)(3 + d + a) does not depend on N. Each agent gets its own
Q-value for its own reward. The RSU critic sees all RSUs. See :mod:`agents.networks` for the tensors.

Losses. TorchRL's :class:`~torchrl.objectives.DDPGLoss` (TD(0) target r + γ(1 − terminated)Q'(s', μ'(s')); with
γ = 0 the target is the reward itself, :class:`ImmediateReward`), or :class:`~torchrl.objectives.TD3Loss` when
twin critics or target smoothing are on (bootstrapped learners only). The critic detaches the context agents'
actions, so the gradient is MADDPG's ∇_{a_i}Q_i. Target networks: ``SoftUpdate`` (τ) or ``HardUpdate``.
Exploration: temporally correlated Ornstein–Uhlenbeck noise per CAV agent across long-term slots
(``agents.noise_kind: ou``; white Gaussian as an option), applied before the shield, and Gaussian noise on the RSU
actions, both with the linear decay of ``AdditiveGaussianModule``. Optimisers: ``Adam(fused=True)``.

Learning aids (each an ``agents.*`` switch): twin critics, target smoothing, delayed actor updates, critic
warm-up, reward normalisation, observation normalisation (``train.warmup_steps`` delays the first update) and a
penalty on the actor's pre-tanh outputs (``action_penalty``).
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
"""(a₀, a₁): the CAV's action (``env/core.py``: the acceleration and steering residuals)."""


N_REWARD_TERMS = 4
"""Columns of ``("cav", "reward_terms")`` (``isac_cosim.env.rewards.TERMS``: risk, collision, rear, efficiency)."""


class ImmediateReward(TD0Estimator):
    """The TD target of a learner with γ = 0: y = r. (TD(0) with γ = 0 gives the same value but evaluates the target
    networks on a next state first; this skips that, so γ = 0 transitions carry no next state.)"""

    def value_estimate(self, tensordict, target_params=None, next_value=None, **kwargs):
        """The TD target y = r, the batch's ``('next', 'reward')`` (B, 1); no network is evaluated."""
        return tensordict.get(("next", self.tensor_keys.reward))


def zero_last_layer(actor: nn.Sequential) -> nn.Sequential:
    """Set the weights and bias of the actor's last ``Linear`` to zero, so that it outputs tanh(0) = 0 for every input:
    an untrained residual policy is its base exactly (MODEL 14.2; residual policy learning, Silver et al. 2018)."""
    last = [m for m in actor.modules() if isinstance(m, nn.Linear)][-1]
    with torch.no_grad():
        last.weight.zero_()
        last.bias.zero_()
    return actor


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
        """γ > 0: the target bootstraps on the next state (target networks and a stored next observation)."""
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

    def __init__(self, spec: LearnerSpec, actor_net: nn.Sequential, cfg: AgentsConfig, device: torch.device,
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
        fused = True if device.type in ("cpu", "cuda") else None  # None: Adam's default
        self.actor_opt = torch.optim.Adam(actor_net.parameters(), lr=cfg.lr_actor, fused=fused)
        self.critic_opt = torch.optim.Adam(list(critic_params.values(True, True)), lr=cfg.lr_critic, fused=fused)
        def buffer(name: str, capacity: int) -> TensorDictReplayBuffer:
            storage = (LazyMemmapStorage(capacity, scratch_dir=f"{scratch_dir}/{name}", device="cpu")
                       if scratch_dir else LazyTensorStorage(capacity, device="cpu"))
            return TensorDictReplayBuffer(storage=storage, sampler=RandomSampler())

        self.buffer = buffer(spec.name, spec.capacity)
        self.rare: TensorDictReplayBuffer | None = None
        """The stratum of rare transitions (``cav_long`` only, when ``agents.rare_fraction`` > 0)."""
        if spec.name == "cav_long" and cfg.rare_fraction > 0.0:
            self.rare = buffer(f"{spec.name}_rare", cfg.buffer_rare)
        self.reward_norm = RunningNorm(1).to(device)
        self._staged: dict[str, list] = {"main": [], "rare": []}
        self._n_staged = 0
        self.updates = 0
        self.actor_updates = 0
        self.last: dict[str, float] = {}

    # ------------------------------------------------------------------------------------------ data
    def add(self, transitions: TensorDict) -> None:
        """Store per-agent transitions (n,) and update the reward statistics. A ``rare`` entry (n,) bool sends rows
        to the rare stratum (when there is one). Insertions are staged and written in batches
        (``TensorDictReplayBuffer.extend`` costs ~1 ms a call); everything that reads the buffers flushes."""
        n = transitions.batch_size[0]
        if n == 0:
            return
        if self.cfg.normalize_rewards:
            self.reward_norm.update(transitions.get(("next", "reward")).to(self.device))
        rare = transitions.get("rare", None)
        if rare is not None:
            transitions = transitions.exclude("rare")
        if self.rare is not None and rare is not None and bool(rare.any()):
            self._staged["rare"].append(transitions[rare])
            transitions = transitions[~rare]
        if transitions.batch_size[0]:
            self._staged["main"].append(transitions)
        self._n_staged += n
        if len(self._staged["main"]) + len(self._staged["rare"]) >= 16:
            self.flush()

    def flush(self) -> None:
        """Write the staged transitions into the replay buffers."""
        for key, target in (("main", self.buffer), ("rare", self.rare)):
            staged = self._staged[key]
            if staged and target is not None:
                target.extend(torch.cat(staged) if len(staged) > 1 else staged[0])
        self._staged = {"main": [], "rare": []}
        self._n_staged = 0

    def buffers(self) -> dict[str, TensorDictReplayBuffer]:
        """The replay buffers by name (for checkpoints)."""
        out = {self.spec.name: self.buffer}
        if self.rare is not None:
            out[f"{self.spec.name}_rare"] = self.rare
        return out

    def __len__(self) -> int:
        return len(self.buffer) + (len(self.rare) if self.rare is not None else 0) + self._n_staged

    def sample(self) -> TensorDict:
        """A minibatch: ``rare_fraction`` of it from the rare stratum when that holds enough rows, the rest from the
        main buffer (all from the main buffer otherwise; all from the rare one while the main one is empty)."""
        self.flush()
        bs, rare = self.cfg.batch_size, self.rare
        k = int(round(bs * self.cfg.rare_fraction)) if rare is not None else 0
        n_rare = len(rare) if rare is not None else 0
        if rare is None or k == 0 or n_rare < k:
            if len(self.buffer) == 0 and rare is not None and n_rare:
                return rare.sample(bs)
            return self.buffer.sample(bs)
        if len(self.buffer) == 0:
            return rare.sample(bs)
        return torch.cat([self.buffer.sample(bs - k), rare.sample(k)])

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
        batch = self.prepare(self.sample(), obs_norm)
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
        """Everything but the buffer contents (saved separately with ``buffers()``' ``dumps``; flushed first)."""
        self.flush()
        return {"loss": self.loss.state_dict(), "actor_opt": self.actor_opt.state_dict(),
                "critic_opt": self.critic_opt.state_dict(), "reward_norm": self.reward_norm.state_dict(),
                "updates": self.updates, "actor_updates": self.actor_updates, "last": dict(self.last),
                "hard_counter": getattr(self.target, "counter", None)}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` saved: loss modules (networks and targets), optimisers, reward
        normaliser, update counters and the hard target update's counter."""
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
    n_candidates: int = 0
    """C, the request learner's action size (0: no request learner)."""

    @classmethod
    def of(cls, layout, cfg: AgentsConfig, n_short: int) -> AgentLayout:
        """The agent's sizes from the environment's ``layout`` (``env.core.Layout``), K =
        ``agents.critic_neighbours`` context CAVs and T = ``n_short`` short-term slots per long-term slot."""
        return cls(layout.n_cav, layout.n_rsu, layout.cav_obs_dim, layout.cav_act_dim, layout.rsu_obs_dim,
                   layout.rsu_act_dim, cfg.critic_neighbours, n_short,
                   layout.n_candidates if cfg.request_learner != "none" else 0)


class Maddpg:
    """The CAV and RSU agents: actors, exploration, normalisers and the learners (module docstring)."""

    def __init__(self, lay: AgentLayout, cfg: AgentsConfig, device: str | torch.device = "cpu",
                 scratch_dir: str | None = None) -> None:
        if cfg.noise_std_end > cfg.noise_std_start:
            raise ConfigError(f"agents.noise_std_end: expected ≤ agents.noise_std_start ({cfg.noise_std_start}), "
                              f"got {cfg.noise_std_end}")
        if lay.cav_act_dim != LONG_ACTION_DIM:
            raise ConfigError(f"the environment's CAV action has {lay.cav_act_dim} entries, this agent expects "
                              f"{LONG_ACTION_DIM}")
        self.lay, self.cfg = lay, cfg
        self.device = torch.device(device)
        hidden = list(cfg.hidden)
        self.actors: dict[str, nn.Sequential] = {
            "cav_long": zero_last_layer(actor_mlp(lay.cav_obs_dim, LONG_ACTION_DIM, hidden)).to(self.device)}
        specs = [LearnerSpec("cav_long", "cav", lay.cav_obs_dim, LONG_ACTION_DIM, 1 + lay.n_neighbours,
                             cfg.gamma_long, cfg.buffer_long, lay.n_short)]
        if lay.n_rsu:
            self.actors["rsu"] = zero_last_layer(actor_mlp(lay.rsu_obs_dim, lay.rsu_act_dim, hidden)).to(self.device)
            specs.append(LearnerSpec("rsu", "rsu", lay.rsu_obs_dim, lay.rsu_act_dim, lay.n_rsu, cfg.gamma_short,
                                     cfg.buffer_short, 1))
        if lay.n_candidates:
            self.actors["cav_req"] = zero_last_layer(actor_mlp(lay.cav_obs_dim, lay.n_candidates, hidden)).to(
                self.device)
            specs.append(LearnerSpec("cav_req", "req", lay.cav_obs_dim, lay.n_candidates, 1, 0.0, cfg.buffer_short,
                                     lay.n_short))
        self.learners = {s.name: Learner(s, self.actors[s.name], cfg, self.device, scratch_dir) for s in specs}
        self.obs_norm = {"cav": RunningNorm(lay.cav_obs_dim).to(self.device),
                         "rsu": RunningNorm(lay.rsu_obs_dim).to(self.device)}
        decay = {"sigma_init": float(cfg.noise_std_start), "sigma_end": float(cfg.noise_std_end),
                 "annealing_num_steps": int(cfg.noise_decay_steps)}
        widths = {"cav": lay.cav_act_dim, "rsu": lay.rsu_act_dim}
        if lay.n_candidates:
            widths["req"] = lay.n_candidates
        self.noise = {group: AdditiveGaussianModule(spec=Bounded(-1.0, 1.0, (widths[group],), device=self.device),
                                                    action_key="action", device=self.device, **decay)
                      for group in (("cav", "rsu") if lay.n_rsu else ("cav",)) + (("req",) if lay.n_candidates else ())}
        self.ou: torch.Tensor | None = None
        """(W, N, 2) the CAV agents' Ornstein–Uhlenbeck states (``agents.noise_kind: ou``), 0 for free slots."""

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
        """Actions of every slot: (W, N, d), (W, N) bool, (W, R, e) → (W, N, 2), (W, R, 2·S) in [−1, 1].

        The CAV actor runs on live slots on the ``long`` phase only (elsewhere the CAV actions are 0: the environment
        applies them on that phase only); free slots get 0. ``explore`` adds the decaying noise: per CAV agent an
        Ornstein–Uhlenbeck process advanced once per long-term slot (reset to 0 where a slot is not live) or white
        Gaussian noise (``agents.noise_kind``), and Gaussian noise on the RSU actions every step. The environment's
        shield then bounds the (noisy) CAV action."""
        dev = self.device
        w, n = cav_mask.shape
        live = cav_mask.to(dev)
        cav = torch.zeros(w, n, self.lay.cav_act_dim, device=dev)
        if phase_long:
            cav[live] = self.actors["cav_long"](self._norm("cav", cav_obs.to(dev))[live])
            if explore:
                cav = self._explore_cav(cav, live)
        if self.lay.n_rsu:
            rsu = self.actors["rsu"](self._norm("rsu", rsu_obs.to(dev)))
            if explore:
                rsu = self._explore("rsu", rsu)
        else:
            rsu = torch.zeros(w, 0, self.lay.rsu_act_dim, device=dev)
        return cav.cpu(), rsu.cpu()

    @torch.no_grad()
    def act_requests(self, cav_obs: torch.Tensor, cav_mask: torch.Tensor, phase_long: bool, explore: bool
                     ) -> torch.Tensor:
        """The request residuals (W, N, C) in [−1, 1] (MODEL 14.4): the ``cav_req`` actor on the live slots on the
        ``long`` phase (0 elsewhere and for free slots; the environment reads them on that phase only), with white
        Gaussian exploration noise when ``explore``."""
        dev = self.device
        w, n = cav_mask.shape
        out = torch.zeros(w, n, self.lay.n_candidates, device=dev)
        if phase_long and self.lay.n_candidates:
            live = cav_mask.to(dev)
            out[live] = self.actors["cav_req"](self._norm("cav", cav_obs.to(dev))[live])
            if explore:
                out = torch.where(live.unsqueeze(-1), self._explore("req", out), out)
        return out.cpu()

    def _explore(self, group: str, action: torch.Tensor) -> torch.Tensor:
        td = TensorDict({"action": action}, batch_size=action.shape[:-1])
        return self.noise[group](td).get("action")

    def _explore_cav(self, cav: torch.Tensor, live: torch.Tensor) -> torch.Tensor:
        if self.cfg.noise_kind == "gaussian":
            return torch.where(live.unsqueeze(-1), self._explore("cav", cav), cav)
        theta, sigma = self.cfg.noise_theta, self.noise_std
        if self.ou is None or self.ou.shape != cav.shape:
            self.ou = torch.zeros_like(cav)
        step = sigma * math.sqrt(2.0 * theta - theta * theta) * torch.randn(cav.shape, device=cav.device)
        self.ou = torch.where(live.unsqueeze(-1), (1.0 - theta) * self.ou + step, torch.zeros_like(cav))
        return torch.where(live.unsqueeze(-1), (cav + self.ou).clamp(-1.0, 1.0), cav)

    def reset_noise(self) -> None:
        """Forget the OU states (a new episode)."""
        self.ou = None

    def step_noise(self) -> None:
        """Advance the exploration-noise decay by one iteration."""
        for module in self.noise.values():
            module.step(1)

    @property
    def noise_std(self) -> float:
        """The exploration noise's current standard deviation (the CAV actors'; decays per iteration)."""
        return float(self.noise["cav"].sigma)

    # ------------------------------------------------------------------------------------------ learning
    def update(self, names: list[str]) -> dict[str, dict[str, float]]:
        """One update of each named learner whose buffers hold a minibatch."""
        out = {}
        for name in names:
            learner = self.learners.get(name)
            if learner is not None and len(learner) >= self.cfg.batch_size:
                norm = self.obs_norm[learner.spec.group] if self.cfg.normalize_observations else None
                out[name] = learner.update(norm)
        return out

    # ------------------------------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Everything that resumes training but the replay buffers: actors, learners (:meth:`Learner.state_dict`),
        observation normalisers, noise modules and the OU noise state."""
        return {"actors": {k: v.state_dict() for k, v in self.actors.items()},
                "learners": {k: v.state_dict() for k, v in self.learners.items()},
                "obs_norm": {k: v.state_dict() for k, v in self.obs_norm.items()},
                "noise": {k: v.state_dict() for k, v in self.noise.items()},
                "ou": None if self.ou is None else self.ou.clone()}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` saved (the same layout and configuration)."""
        for key, part in (("actors", self.actors), ("obs_norm", self.obs_norm), ("noise", self.noise)):
            for name, module in part.items():
                module.load_state_dict(state[key][name])
        for name, learner in self.learners.items():
            learner.load_state_dict(state["learners"][name])
        self.ou = state.get("ou")

    def policy_heads(self) -> dict:
        """What an evaluation checkpoint needs: the actors' hidden sizes and weights (``req``: the request learner's,
        empty without one), and the observation normalisation (None when off)."""
        hidden = list(self.cfg.hidden)
        cpu = {k: {n: t.detach().cpu().clone() for n, t in v.state_dict().items()} for k, v in self.actors.items()}
        norm = None
        if self.cfg.normalize_observations:
            norm = {}
            for group in ("cav", "rsu"):
                loc, scale = self.obs_norm[group].loc_scale()
                norm[group] = {"loc": loc.cpu().clone(), "scale": scale.cpu().clone()}
        return {"hidden": hidden, "cav": [cpu["cav_long"]], "rsu": [cpu["rsu"]] if "rsu" in cpu else [],
                "req": [cpu["cav_req"]] if "cav_req" in cpu else [], "obs_norm": norm}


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
    """Transitions opened at time t for the n agents live then, waiting for their reward and next state."""

    obs: torch.Tensor
    """(n, R, 3 + d) context at t (``rsu``: the raw observations (M, R, d) of the live workers)."""
    action: torch.Tensor
    """(n, R, a) actions of the rows at t (for ``cav_long``: replaced by the executed ones after the first step)."""
    world: torch.Tensor | None
    """(n,) worker of each agent (``rsu``: the live workers (M,), None when every worker is)."""
    rows: torch.Tensor
    """(n, R) slots of the agent (column 0) and its context agents, to gather the next state."""
    reward: torch.Tensor
    """(n,) reward sum so far."""
    terms: torch.Tensor | None = None
    """(n, 4) reward-term sums so far (``cav_long``)."""
    risky: torch.Tensor | None = None
    """(n,) the emergency rule fired on this transition's action (``cav_long``)."""
    steps: int = 0


def _cav_world(p: _Pending) -> torch.Tensor:
    """(n,) the worker of each agent of CAV transitions ``p`` (only RSU transitions may have None)."""
    if p.world is None:
        raise RuntimeError("a CAV transition without the workers of its agents")
    return p.world


class TransitionBuilder:
    """Turns environment steps into per-agent transitions for each learner (two time scales, Algorithm 1).

    Per iteration: :meth:`begin` with the observation and the actions sent, then :meth:`end` with the step's
    result, which returns ``{learner: TensorDict (n,)}`` of completed transitions. A long-term transition opens on
    the ``phase_long`` step; after that step its action becomes the executed one (``("cav", "executed")``: the
    shielded residual, MODEL 14.2); its reward is the one the environment returns on the step that closes the
    long-term slot (computed at τ + 1, MODEL 14.1; the other steps return 0, so the sum over the T steps is it);
    ``terminated`` is a collision in that step. Rows of CAVs that left the network (``("cav", "left")``) and
    bootstrapped transitions still open when the episode is truncated are dropped (their next state does not
    exist). ``rare`` marks the transitions for the rare stratum of the replay (a risk, rear or collision term below
    zero, a termination, the emergency rule active; not the shield's cuts, which exploration makes common). Only
    agents live at t are gathered (work O(n_live·K) per step).
    """

    def __init__(self, agent: Maddpg) -> None:
        self.agent = agent
        self.lay = agent.lay
        self.specs = {name: learner.spec for name, learner in agent.learners.items()}
        self.reset()

    def reset(self) -> None:
        self.pending: dict[str, _Pending] = {}
        self.short_rows: dict[str, list[list[torch.Tensor]]] = {}
        """Per-short-slot transitions collected in the current long-term slot, per step [context (n, R, 3 + d),
        actions (n, R, a), rewards (n, 1)(, next context)]; returned as one TensorDict when the slot closes."""
        r = self.lay.n_rsu
        self._rsu_rot = (torch.arange(r)[:, None] + torch.arange(r)[None, :]) % r
        """(R, R) context rows of each RSU: row r of RSU i is RSU (i + r) mod R."""
        self.cav_idx: torch.Tensor | None = None
        self.cav_valid: torch.Tensor | None = None

    def set_context(self, cav_pos: torch.Tensor, cav_mask: torch.Tensor) -> None:
        """Choose each CAV's K nearest neighbours (at the start of a long-term slot)."""
        w, n = cav_mask.shape
        nbr, ok = nearest_neighbours(cav_pos, cav_mask, self.lay.n_neighbours)
        own = torch.arange(n).expand(w, n).unsqueeze(-1)
        self.cav_idx = torch.cat([own, nbr], dim=-1)
        self.cav_valid = torch.cat([torch.ones(w, n, 1, dtype=torch.bool), ok & cav_mask.unsqueeze(-1)], dim=-1)

    @property
    def _cav_context(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(``cav_idx``, ``cav_valid``), each (W, N, 1 + K): the context slots of each CAV and their validity (set by
        :meth:`set_context`)."""
        if self.cav_idx is None or self.cav_valid is None:
            raise RuntimeError("no CAV context: call set_context() first")
        return self.cav_idx, self.cav_valid

    def begin(self, obs: TensorDict, cav_action: torch.Tensor, rsu_action: torch.Tensor, phase_long: bool,
              active: torch.Tensor, req_action: torch.Tensor | None = None) -> None:
        """Open the transitions of this step. ``active`` (W,) bool: workers whose episode is still running;
        ``req_action`` (W, N, C): the request residuals sent (with a ``cav_req`` learner)."""
        if self.cav_idx is None:
            self.set_context(obs["cav", "position"], obs["cav", "mask"])
        for name, spec in self.specs.items():
            if spec.group == "req":
                if not phase_long:
                    continue
                if req_action is None:
                    raise RuntimeError(f"{name}: the request actions of the long phase are missing")
                req_world, req_slot = torch.nonzero(obs["cav", "mask"] & active[:, None], as_tuple=True)
                rows = req_slot[:, None]
                ones = torch.ones(rows.shape, dtype=torch.bool)
                ctx = context_rows(obs["cav", "observation"], obs["cav", "position"], req_world, rows, ones)
                self.pending[name] = _Pending(ctx, req_action[req_world, req_slot].unsqueeze(1), req_world, rows,
                                              torch.zeros(req_world.shape[0]))
            elif spec.group == "cav":
                if not phase_long:
                    continue
                cav_world, cav_slot = torch.nonzero(obs["cav", "mask"] & active[:, None], as_tuple=True)
                cav_idx, cav_valid_all = self._cav_context
                cav_rows = cav_idx[cav_world, cav_slot]
                cav_valid = cav_valid_all[cav_world, cav_slot]
                ctx = context_rows(obs["cav", "observation"], obs["cav", "position"], cav_world, cav_rows, cav_valid)
                act = cav_action[cav_world[:, None], cav_rows] * cav_valid.unsqueeze(-1)
                n = cav_world.shape[0]
                self.pending[name] = _Pending(ctx, act, cav_world, cav_rows, torch.zeros(n),
                                              torch.zeros(n, N_REWARD_TERMS), torch.zeros(n, dtype=torch.bool))
            else:
                everyone = bool(active.all())
                world = None if everyone else torch.nonzero(active, as_tuple=True)[0]
                rsu_obs, act = obs["rsu", "observation"], rsu_action
                self.pending[name] = _Pending(rsu_obs if everyone else rsu_obs[world],
                                              act if everyone else act[world], world, self._rsu_rot, torch.zeros(0))

    def _rsu_context(self, obs: torch.Tensor) -> torch.Tensor:
        """:func:`context_rows` of every RSU: obs (M, R, d) of M worker-steps → (M·R, R, 3 + d). Row r of RSU i is
        RSU (i + r) mod R; every row is valid and has no geometry (channels 0..2 = 1, 0, 0)."""
        feats = obs[:, self._rsu_rot].flatten(0, 1)
        prefix = feats.new_zeros(*feats.shape[:2], CONTEXT_CHANNELS)
        prefix[..., 0] = 1.0
        return torch.cat([prefix, feats], dim=-1)

    def end(self, nxt: TensorDict, truncated: torch.Tensor) -> dict[str, TensorDict]:
        """Add the step's rewards; close the transitions whose horizon is reached. ``truncated`` (W,) bool.

        The per-short-slot RSU transitions are collected and returned together on the step that closes the long-term
        slot or truncates the episode (one TensorDict and one buffer insertion per long-term slot instead of T; the
        rows and their order are those of per-step emission, and the trainer updates once per long-term slot)."""
        out: dict[str, TensorDict] = {}
        flush_short = bool(nxt["closes_long"].any()) or bool(truncated.any())
        for name in list(self.pending):
            spec, p = self.specs[name], self.pending[name]
            if spec.group == "rsu":
                del self.pending[name]
                self._collect_rsu(spec, nxt, truncated, p)
                continue
            own, world = p.rows[:, 0], _cav_world(p)
            if spec.group == "req":
                p.steps += 1
                if p.steps < spec.horizon:
                    continue
                del self.pending[name]
                keep = ~truncated[world] & ~nxt["cav", "left"][world, own, 0]
                reward = nxt["cav", "request_reward"][world, own, 0][keep].unsqueeze(-1)
                term = torch.zeros(reward.shape, dtype=torch.bool)
                out[name] = TensorDict({"observation": p.obs[keep], "action": p.action[keep],
                                        ("next", "reward"): reward, ("next", "terminated"): term,
                                        ("next", "done"): term.clone()}, batch_size=[reward.shape[0]])
                continue
            if p.steps == 0:
                executed = nxt["cav", "executed"][world[:, None], p.rows]
                p.action = executed * p.obs[..., :1].to(executed.dtype)  # channel 0: the row holds a live agent
                p.risky = nxt["cav", "risky"][world, own].reshape(-1).bool()
            p.steps += 1
            if p.steps < spec.horizon:
                continue  # the environment's CAV rewards are 0 on the steps that do not close the slot
            del self.pending[name]
            p.reward = nxt["cav", "reward"][world, own, 0]
            p.terms = terms = nxt["cav", "reward_terms"][world, own]
            if p.risky is None:
                raise RuntimeError(f"{name}: a CAV transition without its risky flags")
            risky = p.risky
            keep = ~truncated[world] & ~nxt["cav", "left"][world, own, 0]
            sel_all = bool(keep.all())

            def sel(x: torch.Tensor, keep: torch.Tensor = keep, all_: bool = sel_all) -> torch.Tensor:
                return x if all_ else x[keep]

            term = sel(nxt["cav", "terminated"][p.world, own, 0]).unsqueeze(-1)
            data = {"observation": sel(p.obs), "action": sel(p.action), ("next", "reward"): sel(p.reward).unsqueeze(-1),
                    ("next", "terminated"): term, ("next", "done"): term.clone(),
                    ("next", "observation"): sel(self._next_context(spec, nxt, p)),
                    "rare": sel((terms[:, :3] < 0).any(-1) | risky) | term[:, 0]}
            out[name] = TensorDict(data, batch_size=[term.shape[0]])
        if flush_short:
            for name in self.short_rows:
                out[name] = self._short_transitions(name)
            self.short_rows = {}
        if bool(nxt["phase_long"].any()):
            self.set_context(nxt["cav", "position"], nxt["cav", "mask"])
        return out

    def _collect_rsu(self, spec: LearnerSpec, nxt: TensorDict, truncated: torch.Tensor, p: _Pending) -> None:
        """One short-term slot's RSU transitions, kept as the raw (M, R, ·) arrays of the live workers (observation,
        action, reward; the next observation if γ_short > 0, then without truncated workers) until :meth:`end`
        returns the long-term slot's together (:meth:`_short_transitions` builds the contexts once)."""
        reward = nxt["rsu", "reward"]
        parts = [p.obs, p.action, reward if p.world is None else reward[p.world]]
        if spec.bootstrapped:
            nxt_obs = nxt["rsu", "observation"]
            parts.append(nxt_obs if p.world is None else nxt_obs[p.world])
            live = ~(truncated if p.world is None else truncated[p.world])
            if not bool(live.all()):
                parts = [x[live] for x in parts]
        self.short_rows.setdefault(spec.name, []).append(parts)

    def _short_transitions(self, name: str) -> TensorDict:
        """The collected RSU transitions of the long-term slot (``short_rows``) as one TensorDict (M·R,): the rows
        and their order (step, worker, RSU) are those of per-step emission."""
        parts = [torch.cat(xs) if len(xs) > 1 else xs[0] for xs in zip(*self.short_rows[name])]
        obs, act, reward = parts[:3]
        n = obs.shape[0] * obs.shape[1]
        term = torch.zeros(n, 1, dtype=torch.bool)
        data = {"observation": self._rsu_context(obs), "action": act[:, self._rsu_rot].flatten(0, 1),
                ("next", "reward"): reward.reshape(n, 1), ("next", "terminated"): term, ("next", "done"): term.clone()}
        if len(parts) > 3:
            data[("next", "observation")] = self._rsu_context(parts[3])
        return TensorDict(data, batch_size=[n])

    def _next_context(self, spec: LearnerSpec, nxt: TensorDict, p: _Pending) -> torch.Tensor:
        world = _cav_world(p)
        valid = nxt["cav", "mask"][world[:, None], p.rows]
        valid[:, 0] = True
        return context_rows(nxt["cav", "observation"], nxt["cav", "position"], world, p.rows, valid)

    # ------------------------------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """The open transitions, the CAV contexts and the collected RSU rows (a checkpoint inside an episode)."""
        return {"pending": {k: vars(v).copy() for k, v in self.pending.items()}, "cav_idx": self.cav_idx,
                "cav_valid": self.cav_valid, "short_rows": {k: list(v) for k, v in self.short_rows.items()}}

    def load_state_dict(self, state: dict) -> None:
        """Restore what :meth:`state_dict` saved."""
        self.pending = {k: _Pending(**v) for k, v in state["pending"].items()}
        self.cav_idx, self.cav_valid = state["cav_idx"], state["cav_valid"]
        self.short_rows = {k: list(v) for k, v in state.get("short_rows", {}).items()}
