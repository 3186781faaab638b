"""A pure-torch toy with a known optimum, served through the trainer's environment-pool interface (no SUMO).

Each of the W worlds holds N cars, each behind its own leader (1-D, far apart from each other), and R RSUs:

* car: state gap error x [m] and closing speed v = v_leader − v_car [m/s]; observation [x/10, v/5, phase_long];
  the long-term action a₀ sets u = 2·a₀ m/s² for the T short-term steps of dt = 0.25 s (ẋ = v, v̇ = −u);
  reward −(x/10)² − 0.1·(v/5)² after the long-term slot (returned on the step that closes it, as the environment does,
  MODEL 14.1). Holding the gap (x → 0, v → 0) is optimal, so at v = 0 the optimal acceleration has the sign of x (too
  far: speed up). a₁ does not matter.
* RSU: observation z ~ U(−1, 1), redrawn every step; action a; reward −(a − z/2)²: a bandit (γ = 0) whose optimum
  is a = z/2.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict

from isac_cosim.env.core import Layout


class GapToyPool:
    def __init__(self, n_workers: int = 1, n_cav: int = 4, n_rsu: int = 1, episode_steps: int = 40,
                 n_short: int = 2, dt_s: float = 0.25) -> None:
        self.n, self.n_cav, self.n_rsu = n_workers, n_cav, n_rsu
        self.episode_steps, self.n_short, self.dt = episode_steps, n_short, dt_s
        self.short_slot_s = dt_s
        self.layout = Layout(n_cav=n_cav, n_rsu=n_rsu, n_candidates=1, n_slots=0, cav_obs_dim=3, cav_act_dim=2,
                             rsu_obs_dim=1, rsu_act_dim=1)
        self.steps_taken = 0

    def reset(self, seeds) -> TensorDict:
        self.gens = [torch.Generator().manual_seed(int(s)) for s in seeds]
        self.x = torch.stack([torch.rand(self.n_cav, generator=g) * 16 - 8 for g in self.gens])
        self.v = torch.stack([torch.rand(self.n_cav, generator=g) * 4 - 2 for g in self.gens])
        self.u = torch.zeros_like(self.x)
        self._draw_z()
        self.t = 0
        return self._obs()

    def _draw_z(self) -> None:
        self.z = torch.stack([torch.rand(self.n_rsu, generator=g) * 2 - 1 for g in self.gens])

    def _obs(self) -> TensorDict:
        w = self.n
        phase = self.t % self.n_short == 0
        cav_obs = torch.stack([self.x / 10, self.v / 5, torch.full_like(self.x, float(phase))], dim=-1)
        pos = torch.stack([torch.arange(self.n_cav, dtype=torch.float32) * 1000.0,
                           torch.zeros(self.n_cav)], dim=-1).expand(w, self.n_cav, 2)
        return TensorDict({"cav": TensorDict({"observation": cav_obs.float(),
                                              "mask": torch.ones(w, self.n_cav, dtype=torch.bool),
                                              "position": pos.clone()}, [w, self.n_cav]),
                           "rsu": TensorDict({"observation": self.z.unsqueeze(-1).float()}, [w, self.n_rsu]),
                           "phase_long": torch.full((w,), phase)}, [w])

    def step(self, cav_action: torch.Tensor, rsu_action: torch.Tensor) -> TensorDict:
        if self.t % self.n_short == 0:
            self.u = 2.0 * cav_action[..., 0].clamp(-1, 1)
            self.executed = cav_action.clamp(-1, 1).clone()
        self.x = (self.x + self.v * self.dt).clamp(-30, 30)
        self.v = (self.v - self.u * self.dt).clamp(-10, 10)
        cav_r = -(self.x / 10) ** 2 - 0.1 * (self.v / 5) ** 2
        rsu_r = -(rsu_action[..., 0] - self.z / 2) ** 2
        self.t += 1
        closes = self.t % self.n_short == 0
        cav_r = cav_r * closes
        self.steps_taken += 1
        self._draw_z()
        out = self._obs()
        shape = (self.n, self.n_cav)
        out.set(("cav", "reward"), cav_r.unsqueeze(-1).float())
        out.set(("cav", "reward_terms"), torch.cat([cav_r.unsqueeze(-1), torch.zeros(*shape, 3)], -1).float())
        out.set(("cav", "terminated"), torch.zeros(*shape, 1, dtype=torch.bool))
        out.set(("cav", "left"), torch.zeros(*shape, 1, dtype=torch.bool))
        out.set(("cav", "executed"), self.executed.float())
        out.set(("cav", "risky"), torch.zeros(shape, dtype=torch.bool))
        out.set(("cav", "clipped"), torch.zeros(shape, dtype=torch.bool))
        out.set("closes_long", torch.full((self.n,), closes))
        out.set(("rsu", "reward"), rsu_r.unsqueeze(-1).float())
        out.set("truncated", torch.full((self.n,), self.t >= self.episode_steps))
        return out

    def summaries(self) -> list[dict]:
        return [{"gap_abs_m": float(self.x[w].abs().mean())} for w in range(self.n)]

    def close(self) -> None:
        pass


def evaluate_gap(actor, seeds=range(50, 58), n_short: int = 2) -> float:
    """Mean |gap error| over the last quarter of deterministic episodes driven by ``actor`` (obs → a₀)."""
    pool = GapToyPool(n_workers=len(list(seeds)), n_short=n_short)
    obs = pool.reset(list(seeds))
    tail = []
    with torch.no_grad():
        for t in range(pool.episode_steps):
            a0 = actor(obs["cav", "observation"])
            cav = torch.zeros(pool.n, pool.n_cav, 2)
            cav[..., 0] = a0[..., 0]
            obs = pool.step(cav, torch.zeros(pool.n, pool.n_rsu, 1))
            if t >= 3 * pool.episode_steps // 4:
                tail.append(pool.x.abs().mean())
    return float(torch.stack(tail).mean())
