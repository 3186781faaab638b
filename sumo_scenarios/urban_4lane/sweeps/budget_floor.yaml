# The equal-budget experiment (budget.yaml), third part: `voi_decision` without its floor (DL_th = 0), so that the
# request budget binds and the decision-ranked ordering can be compared with the others at the same delivered count
# (with DL_th = 0.125 bit it asks for about 4.5 HDV reports per CAV-second at every budget). scripts/budget_study.py
# labels its rows `voi_decision (DL_th 0)`.
#   isac-cosim sweep sumo_scenarios/urban_4lane/sweeps/budget_floor.yaml --out sweeps/budget_floor --workers 2
name: budget_floor
title: "voi_decision without its DL_th floor, at equal request budgets (urban_4lane, high density)"
scenario: ../urban_4lane.sumocfg
config: ../paper.yaml
set: {voi.threshold_bits: 0.0}
seeds: 5
policies: [voi_decision]
metrics: [cr_ratio, ttc_p05_s, ttc_mean_s, rear_cr_ratio, collisions, hdv_estimates_delivered, items_requested,
          cavs_mean, sim_seconds, delivery_ratio]
plot: [cr_ratio, ttc_p05_s, hdv_estimates_delivered]
axes:
  control.request_budget:
    label: "request budget [items per CAV per short-term slot]"
    values: [1, 2, 4, 8, auto]
