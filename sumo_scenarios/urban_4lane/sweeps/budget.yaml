# The equal-budget experiment (issue 19, MODEL 8 and 8.1): request orderings compared at the same request budget.
#   isac-cosim sweep sumo_scenarios/urban_4lane/sweeps/budget.yaml --out sweeps/budget --workers 2 [--resume]
#   isac-cosim sweep sumo_scenarios/urban_4lane/sweeps/budget_refs.yaml --out sweeps/budget_refs --workers 2
#   isac-cosim figures sweeps/budget sweeps/budget_refs --out sweeps/budget/figures
#
# control.request_budget caps the items every ordering asks for, per CAV and short-term slot (auto: what the RUs
# carry, the orderings' own appetite). `all` under a cap is "nearest first, every candidate up to the cap". The
# references that make no requests (`none`, `genie`) do not depend on the budget: they are in budget_refs.yaml so
# they run once per seed. Plot the CR ratio and the 5th-percentile TTC against hdv_estimates_delivered per
# CAV-second (hdv_estimates_delivered / (cavs_mean · sim_seconds)).
name: budget
title: "Request orderings at equal request budgets (urban_4lane, high density)"
scenario: ../urban_4lane.sumocfg
config: ../paper.yaml           # 120 s warm-up; 60 s measured
seeds: 5
policies: [random, aoi, nearest, ttc, voi, voi_decision, all]
metrics: [cr_ratio, ttc_p05_s, ttc_mean_s, rear_cr_ratio, collisions, hdv_estimates_delivered, items_requested,
          cavs_mean, sim_seconds, delivery_ratio]
plot: [cr_ratio, ttc_p05_s, hdv_estimates_delivered]
axes:
  control.request_budget:
    label: "request budget [items per CAV per short-term slot]"
    values: [1, 2, 4, 8, auto]
