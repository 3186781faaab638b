"""Actor and critic networks of the two-time-scale MADDPG (paper Section V; built from TorchRL's ``MLP``).

Context tensors. A learner sees each agent together with a fixed number of *context* agents: for a CAV its K
nearest CAVs (``agents.critic_neighbours``), for an RSU all the other RSUs. One agent's sample is a
``(1 + K, 3 + d)`` tensor: row 0 is the agent itself, rows 1…K its context agents, and the channels are

* 0: ``valid`` (1 if the row holds a live agent, else 0; row 0 is always 1),
* 1–2: the row agent's position relative to the agent, /100 m (CAVs; 0 for RSUs),
* 3…: the row agent's observation (d features).

Putting the validity and the geometry into the observation tensor keeps the learners' inputs at TorchRL's
(``observation``, ``action``) pair, so :class:`torchrl.objectives.DDPGLoss` and :class:`~torchrl.objectives.TD3Loss`
run unchanged on it. The actors read only channels 3…; the critics read everything.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn
from torchrl.modules import MLP

CONTEXT_CHANNELS = 3
"""Channels in front of the observation in a context tensor: valid, relative x, relative y."""


def actor_mlp(obs_dim: int, act_dim: int, hidden: Sequence[int]) -> nn.Sequential:
    """A deterministic actor: ReLU MLP with a tanh output in [−1, 1] (the environment's action box).

    Same layer layout as :func:`agents.checkpoint.mlp` (``Linear, ReLU, …, Linear, Tanh``), so that its state dict
    loads there. (B…, d) → (B…, act_dim)."""
    body = MLP(in_features=obs_dim, out_features=act_dim, num_cells=list(hidden), activation_class=nn.ReLU)
    return nn.Sequential(*body, nn.Tanh())


class ContextActor(nn.Module):
    """Applies a shared actor to every row of a context tensor: (B, 1 + K, 3 + d) → (B, 1 + K, a).

    Used inside the losses, where the actor proposes actions for the agent and its context agents (TorchRL's MADDPG
    recipe does the same: every agent's action comes from the current policy)."""

    def __init__(self, net: nn.Module) -> None:
        super().__init__()
        self.net = net

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """(B…, 1 + K, 3 + d) contexts → (B…, 1 + K, a) actions: the shared actor on each row's features
        (the 3 context channels dropped); with gradients on, only the agent's own row (row 0) keeps its graph."""
        x = obs[..., CONTEXT_CHANNELS:]
        if not torch.is_grad_enabled() or x.shape[-2] == 1:
            return self.net(x)
        with torch.no_grad():  # the critic detaches the context agents' actions: no graph for their rows
            others = self.net(x[..., 1:, :])
        return torch.cat([self.net(x[..., :1, :]), others], dim=-2)


class ContextCritic(nn.Module):
    """Q_i(o_i, a_i, {o_j, a_j, p_j − p_i}_{j ∈ context(i)}) for one agent i: (B, 1 + K, 3 + d), (B, 1 + K, a) → (B, 1).

    Rows of absent agents are zeroed (their ``valid`` flag stays in the input), so a free slot cannot move the
    value. The context agents' actions are detached: the actor loss's gradient reaches the policy only through the
    agent's own action, ∇_{a_i} Q_i, as in MADDPG (Lowe et al. 2017), although all rows of the proposal come from
    the current (shared) policy. The input size (1 + K)(3 + d + a) does not depend on the number of agents.
    """

    def __init__(self, n_rows: int, obs_dim: int, act_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.n_rows, self.obs_dim, self.act_dim = n_rows, obs_dim, act_dim
        self.in_features = n_rows * (CONTEXT_CHANNELS + obs_dim + act_dim)
        self.mlp = MLP(in_features=self.in_features, out_features=1, num_cells=list(hidden), activation_class=nn.ReLU)

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q (B, 1) of contexts ``obs`` (B, 1 + K, 3 + d) and their actions (B, 1 + K, a): invalid rows are
        zeroed, the context agents' actions detached."""
        valid = obs[..., :1]
        own, others = action[..., :1, :], action[..., 1:, :].detach()
        action = torch.cat([own, others], dim=-2) * valid
        x = torch.cat([obs * valid, action], dim=-1)
        return self.mlp(x.flatten(-2))


def critic_input_size(n_rows: int, obs_dim: int, act_dim: int) -> int:
    """Input features of a :class:`ContextCritic` (independent of the number of agents)."""
    return n_rows * (CONTEXT_CHANNELS + obs_dim + act_dim)


class RunningNorm(nn.Module):
    """Running mean and variance of feature vectors (Chan et al.'s parallel update), for observation and reward
    normalisation. ``normalize`` maps x to (x − mean)/std (``center=False``: x/std); std is floored at ``eps``
    and is 1 until two samples have been seen. The statistics are buffers, so they travel in state dicts."""

    count: torch.Tensor
    mean: torch.Tensor
    m2: torch.Tensor
    """The buffers (registered in ``__init__``): sample count (), mean (dim,), sum of squared deviations (dim,)."""

    def __init__(self, dim: int, eps: float = 1e-3) -> None:
        super().__init__()
        self.eps = eps
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(dim, dtype=torch.float64))
        self.register_buffer("m2", torch.zeros(dim, dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        """Add samples (n, dim)."""
        x = x.reshape(-1, self.mean.numel()).to(torch.float64)
        n = x.shape[0]
        if n == 0:
            return
        mean_b = x.mean(0)
        m2_b = ((x - mean_b) ** 2).sum(0)
        total = self.count + n
        delta = mean_b - self.mean
        self.mean += delta * (n / total)
        self.m2 += m2_b + delta**2 * (self.count * n / total)
        self.count.copy_(total)

    def std(self) -> torch.Tensor:
        """(dim,) float64 sample standard deviation, floored at ``eps`` (ones before two samples)."""
        if self.count < 2:
            return torch.ones_like(self.mean)
        return torch.sqrt(self.m2 / (self.count - 1)).clamp_min(self.eps)

    def normalize(self, x: torch.Tensor, center: bool = True) -> torch.Tensor:
        """``x`` (…, dim) as (x − mean)/std (``center=False``: x/std), in ``x``'s dtype (:meth:`loc_scale`)."""
        loc, scale = self.loc_scale()
        if center:
            return (x - loc.to(x.dtype)) / scale.to(x.dtype)
        return x / scale.to(x.dtype)

    def loc_scale(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(mean, std) as float32 (0 and 1 before two samples): what :meth:`normalize` uses, and what a checkpoint
        stores for evaluation."""
        mean = self.mean if self.count >= 2 else torch.zeros_like(self.mean)
        return mean.float(), self.std().float()
