"""Policy building blocks shared by the heuristic baselines (``agents/``) and the RL environment (``env/``).

* :mod:`~isac_cosim.control.controller` — the CAV control laws (MODEL 7): car following and lane keeping;
* :mod:`~isac_cosim.control.planning` — request budgeting and the default radio plan (MODEL 5, 12).

They act on the policy-facing types of :mod:`isac_cosim.sim.types`, never on SUMO's truth.
"""
