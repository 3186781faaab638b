"""The agents' side of one episode: slots, observations and decoded actions, from the policy-facing views only.

:class:`AgentState` is what the environment core (``env/core.py``, driven by external actions) and the learned
policy (``env/policy.py``, a plain :class:`~isac_cosim.sim.types.Policy` driven by :class:`CoSimulation`) share, so
that both compute the same observations and execute the same commands. It holds

* the CAV slots and the RSUs' served lists (``env/pool.py``);
* the observation arrays, written by :meth:`open_long` (the long-term part, from the :class:`LongTermView` and the
  shield's command on the base's controls), :meth:`slot_cav` and :meth:`slot_rsu` (the per-slot part), encoded by
  ``env/features.py``;
* the base's controls of the long-term slot, the shield's bounds, and what the last decoded actions executed
  (``env/actions.py``).

Its inputs are views, the base's decisions and the previous short-term slot's record (what the RSUs served): never
the simulator's state or the truth (MODEL 7.3).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from isac_cosim.config import Config
from isac_cosim.control.shield import shield_bound, shielded_command
from isac_cosim.env.actions import CAV_ACTION_DIM, ResidualActivity, cav_controls, heuristic_cav_action, rsu_plan
from isac_cosim.env.features import cav_layout, long_term_cav_features, phase, rsu_features, rsu_layout, slot_features
from isac_cosim.env.pool import CavSlots, Served
from isac_cosim.sim.records import ShortSlotRecord
from isac_cosim.sim.types import Controls, LongTermView, RadioPlan, ShortTermView


class AgentState:
    """N CAV slots and R RSUs of one episode (module docstring). ``n_rsu`` None: set by :meth:`ensure_rsus` from the
    first short-term view (a policy does not know the RSUs before)."""

    def __init__(self, n_cav: int, n_rsu: int | None, config: Config) -> None:
        self.config = config
        self.n_short = config.time.short_slots
        self.cav_layout = cav_layout(config.voi.n_slots, config.agents.n_candidates)
        self.rsu_layout = rsu_layout()
        self.slots = CavSlots(n_cav)
        self.cav_obs = np.zeros((n_cav, self.cav_layout.width), np.float32)
        self.cav_pos_m = np.zeros((n_cav, 2), np.float32)
        """(N, 2) position of each bound CAV slot at the start of the long-term slot (0 for free slots). For
        centralised critics that pick each agent's nearest neighbours during training; never an actor input."""
        self.cav_executed = np.zeros((n_cav, CAV_ACTION_DIM), np.float32)
        """(N, 2) the CAV actions executed in the current long-term slot, in action units (the shielded residual;
        0 where the emergency rule overrode), set by :meth:`cav_command`."""
        self.cav_risky = np.zeros(n_cav, bool)
        """(N,) the emergency rule fired in the current long-term slot (a transition for the rare replay stratum)."""
        self.cav_clipped = np.zeros(n_cav, bool)
        """(N,) the shield cut the residual in the current long-term slot."""
        self.activity = ResidualActivity()
        self.served = Served.empty()
        self._n_rsu: int | None = None
        self.rsu_obs = np.zeros((0, self.rsu_layout.width), np.float32)
        if n_rsu is not None:
            self.ensure_rsus(n_rsu)
        self._base_controls: Controls | None = None
        self._bound_u: np.ndarray | None = None
        self._slot_cols = {name: self.cav_layout.column(name) for name in ("last_rate", "pending_items",
                                                                           "phase_long", "slot_fraction")}

    def ensure_rsus(self, n_rsu: int) -> None:
        """Size the RSU side for ``n_rsu`` RSUs (once)."""
        if self._n_rsu is None:
            self._n_rsu = int(n_rsu)
            self.rsu_obs = np.zeros((self._n_rsu, self.rsu_layout.width), np.float32)
        elif self._n_rsu != n_rsu:
            raise ValueError(f"{n_rsu} RSUs, but the agents were sized for {self._n_rsu}")

    @property
    def n_rsu(self) -> int:
        """R, the number of RSUs (set by :meth:`ensure_rsus`)."""
        if self._n_rsu is None:
            raise RuntimeError("the RSUs are not sized yet: call ensure_rsus() first")
        return self._n_rsu

    @property
    def base_controls(self) -> Controls:
        """The base policy's controls of the current long-term slot (set by :meth:`open_long`)."""
        if self._base_controls is None:
            raise RuntimeError("no long-term slot is open: call open_long() first")
        return self._base_controls

    @property
    def bound_u(self) -> np.ndarray:
        """(n_cav,) the shield's acceleration bound of the view's CAVs for the current long-term slot [m/s²] (set by
        :meth:`open_long`)."""
        if self._bound_u is None:
            raise RuntimeError("no long-term slot is open: call open_long() first")
        return self._bound_u

    @property
    def slot_of_view(self) -> np.ndarray:
        """(n_cav,) the slot of each CAV of the current view, −1 where it has none."""
        return self.slots.of_view

    # ------------------------------------------------------------------------------------------ long-term slot
    def open_long(self, view: LongTermView, base_controls: Controls) -> None:
        """Start long-term slot τ: carry the served lists over to its rows, bind its new CAVs, keep the base's
        controls and the shield's bounds, and write the long-term part of the CAV observations (the :data:`SLOT`
        columns of the bound CAVs are set to 0; :meth:`slot_cav` fills them)."""
        cfg = self.config
        if self.served.rows.size:
            self.served = self.served.carry_over(view.vehicle_index, self.n_rsu)
        self.slots.bind(view.cav_ids)
        self._base_controls = base_controls
        zero = np.zeros(view.cav_rows.size)
        self._bound_u = bound_u = shield_bound(view, cfg)
        emergency = base_controls.emergency if base_controls.emergency is not None else zero.astype(bool)
        shield = shielded_command(bound_u, base_controls.u_mps2, emergency, zero, cfg)
        full = long_term_cav_features(view, shield, cfg, self.cav_layout)
        slots = self.slots.of_view
        bound = slots >= 0
        self.cav_obs[slots[bound]] = full[bound]
        self.cav_pos_m[slots[bound]] = view.snapshot.pos_m[view.cav_rows[bound], :2]

    def release(self, arrived: Sequence[str]) -> np.ndarray:
        """Release the slots of the CAVs that arrived (their observations and positions become 0)."""
        slots = self.slots.release(arrived)
        self.cav_obs[slots] = 0.0
        self.cav_pos_m[slots] = 0.0
        return slots

    def cav_command(self, view: LongTermView, action: np.ndarray) -> Controls:
        """The controls of the long-term slot with the CAV actions (N, 2), clipped to [−1, 1], applied
        (``env/actions.py``); records what was executed and the residual's activity."""
        cmd = cav_controls(view, self.base_controls, self.bound_u, self.slots.of_view, action, self.config)
        slots = self.slots.of_view[self.slots.of_view >= 0]
        self.cav_executed[:] = 0.0
        self.cav_risky[:] = False
        self.cav_clipped[:] = False
        self.cav_executed[slots] = cmd.executed
        self.cav_risky[slots] = cmd.risky
        self.cav_clipped[slots] = cmd.clipped
        if cmd.residual is not None:
            self.activity.add(cmd.residual)
        return cmd.controls

    def heuristic_cav_action(self) -> np.ndarray:
        """The CAV actions (N, 2) that reproduce the base policy in the current long-term slot."""
        return heuristic_cav_action(self.base_controls, self.slots.of_view, self.slots.n, self.config)

    # ------------------------------------------------------------------------------------------ short-term slot
    def slot_cav(self, t: int, rate_bps: np.ndarray, pending_items: np.ndarray) -> None:
        """The :data:`SLOT` columns of the bound CAVs in short-term slot t: ``rate_bps`` (n_cav,) the rate each CAV of
        the view got in the last short-term slot, ``pending_items`` (n_cav,) its queued V2X items."""
        slots = self.slots.of_view
        bound = slots >= 0
        b = slots[bound]
        for name, value in slot_features(rate_bps[bound], np.asarray(pending_items)[bound], t, self.n_short).items():
            self.cav_obs[b, self._slot_cols[name]] = value

    def slot_rsu(self, t: int, predict_pos: Callable[[np.ndarray], np.ndarray], is_cav: np.ndarray,
                 rsu_pos_m: np.ndarray, rsu_axis: np.ndarray) -> None:
        """The RSU observations of short-term slot t (``predict_pos``: ``ShortTermView.predict_pos``)."""
        lay = self.rsu_layout
        self.rsu_obs[:, lay.span("served")] = rsu_features(self.served, self.n_rsu, predict_pos, is_cav, rsu_pos_m,
                                                           rsu_axis, self.config)
        self.rsu_obs[:, lay.span("phase")] = phase(t, self.n_short)

    def idle_rsu(self, t: int) -> None:
        """The RSU observations when no slot is open (the episode ended): 0 but the phase."""
        self.rsu_obs[:] = 0.0
        self.rsu_obs[:, self.rsu_layout.span("phase")] = phase(t, self.n_short)

    def radio_plan(self, plan: RadioPlan, short: ShortTermView, rsu_action: np.ndarray) -> RadioPlan:
        """The base's plan with the RSU actions (R, 2·S), clipped to [−1, 1], applied (``env/actions.py``)."""
        return rsu_plan(plan, self.served, rsu_action, self.n_rsu, short.snapshot.n_vehicles,
                        self.config.radio.n_antennas)

    def remember(self, record: ShortSlotRecord, vehicle_index: np.ndarray) -> None:
        """What each RSU served in the short-term slot of ``record`` (``vehicle_index``: of its long-term slot): its
        next observation and action slots."""
        self.served = Served.remember(record.allocation, record.veh_rows, record.outcome, vehicle_index, self.n_rsu)


__all__ = ["AgentState"]
