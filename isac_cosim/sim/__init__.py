"""The co-simulation core (ARCHITECTURE ``sim/``): the two-time-scale loop of MODEL 1 and what it composes.

* :mod:`~isac_cosim.sim.loop` — :class:`CoSimulation`, the loop; policy-agnostic, knows no RL;
* :mod:`~isac_cosim.sim.types` — what a policy is handed and returns (views, controls, radio plans);
* :mod:`~isac_cosim.sim.perception` — what each CAV knows (on-board sensor, V2X, ISAC reports) and the
  network's tracks;
* :mod:`~isac_cosim.sim.selection` — candidate sets and the VoI samples of each long-term slot (MODEL 8);
* :mod:`~isac_cosim.sim.records` — the per-slot records handed to observers, run counters and the run summary;
* :mod:`~isac_cosim.sim.registry` — stable integer indices for SUMO ids.

It imports from ``traffic/``, ``radio/``, ``voi/`` and ``safety``; nothing below imports it.
"""
