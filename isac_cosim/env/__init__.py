"""isac_cosim_v0: a PettingZoo ParallelEnv over the SUMO + ISAC co-simulation.

| | |
|---|---|
| Import | ``from isac_cosim.env import parallel_env`` |
| API | PettingZoo ``ParallelEnv`` (1.27); TorchRL ``EnvBase`` in ``isac_cosim.env.torchrl`` |
| Agents | ``cav_0 … cav_{N−1}`` (slots bound to SUMO ids at departure, released at arrival, never revived), \
``rsu_0 … rsu_{R−1}`` |
| Action shape | CAV (2,), RSU (2·S,) — float32 Box(−1, 1): residuals on the base policy (MODEL 14.2) |
| Observation shape | CAV (14 + 8 + 6·n_slots + 5·C,), RSU (6·S + 2,) — float32 |
| Time scales | one step = one short-term slot δ; (u, α) applied on the ``long`` phase (first slot of Δ) |
| Defaults | C = 8 candidates, n_slots = 4, S = 8, T = 10, δ = 10 ms |
| Version | v0 (isac-cosim 0.1) |

``parallel_env(scenario, config=None, **overrides)`` is the public constructor: ``overrides`` are
``section__key=value`` config overrides (e.g. ``time__duration_s=20``) or the keywords ``route_files``,
``duration_s``, ``n_cav_slots``, ``isolate`` (run SUMO in a child process; default: only when this process
already runs one), ``base_policy`` (the baseline the actions are residuals on, e.g.
``agents.policy.make_policy("ttc", config)``; default: the built-in ``none``). The observation features, their
scales and ranges (the spaces' bounds) are the table of ``env/features.py`` (listed in ``docs/observations.md``);
the action, reward and phase conventions are documented in ``env/core.py`` and ``env/actions.py``. A trained
checkpoint runs in a plain co-simulation as the policy of ``env/policy.py``, on the same observations.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from isac_cosim.config import Config, load_config, to_dict

ENV_KEYWORDS = ("route_files", "duration_s", "n_cav_slots", "isolate", "base_policy")


def parallel_env(scenario: str | Path, config: Config | str | Path | None = None, **overrides: Any):
    """Build the PettingZoo environment for a ``.sumocfg`` (see the module docstring)."""
    from isac_cosim.env.pettingzoo import IsacParallelEnv

    kwargs = {k: overrides.pop(k) for k in list(overrides) if k in ENV_KEYWORDS}
    sets = [f"{k.replace('__', '.')}={v}" for k, v in overrides.items()]
    if isinstance(config, (str, Path)):
        cfg = load_config(config, sets)
    else:
        cfg = load_config(None, sets, extra=to_dict(config) if config is not None else None)
    return IsacParallelEnv(scenario, cfg, **kwargs)


__all__ = ["parallel_env"]
