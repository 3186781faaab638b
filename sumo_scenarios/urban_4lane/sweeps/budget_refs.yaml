# The references of the equal-budget experiment (budget.yaml): no requests, so no budget; one run per seed.
name: budget_refs
title: "References of the equal-budget experiment: no information beyond the sensors, and the truth"
scenario: ../urban_4lane.sumocfg
config: ../paper.yaml
seeds: 5
policies: [none, genie]
metrics: [cr_ratio, ttc_p05_s, ttc_mean_s, rear_cr_ratio, collisions, hdv_estimates_delivered, items_requested,
          cavs_mean, sim_seconds, delivery_ratio]
plot: [cr_ratio, ttc_p05_s]
axes:
  control.request_budget:
    label: "request budget (none and genie make no requests)"
    values: [auto]
