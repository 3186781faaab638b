# Paper Fig. 2: TTC and CRB against the number of CAVs (a, b), of HDVs (c, d) and of RSUs (e, f).
#   isac-cosim sweep sumo_scenarios/urban_4lane/sweeps/fig2.yaml --out sweeps/fig2 [--backend ray] [--resume]
#
# CAV and HDV counts are nominal steady-state counts in the network: the demand files demand_cav{N}_hdv{M}.rou.xml
# of generate.py hold about 60 (low), 100 (v100), 160 (medium) and 310 (high) vehicles with the through traffic's
# HDV share set to give about N CAVs and M HDVs (turning, merging, side-street and bus traffic is always HDV, so the
# HDV counts run a little above M). The measured means are the metrics cavs_mean and hdvs_mean.
# RSU counts use explicit layouts (traffic.rsu_mode: yaml) spread evenly along the 1 km arterial, alternating
# kerbs as in rsus.add.xml; 4 RSUs is exactly the layout of rsus.add.xml.
name: fig2
title: "Fig. 2: TTC and CRB against the numbers of CAVs, HDVs and RSUs (urban_4lane)"
scenario: ../urban_4lane.sumocfg
config: ../paper.yaml           # Table I: 4 RSUs, M = 32, K = 64, T = 10; 120 s warm-up, 60 s measured
seeds: 5
policies:                       # the proposed policy first, then the baselines of MODEL 12
  - voi                         # stands in for the paper's VoI-MADDPG until a trained checkpoint exists
  - none
  - all
  - nearest
  - ttc
  - dou_lite                    # benchmark 1 of the paper (Dou et al. 2023, reconstructed: MODEL 12)
  - liu_lite                    # benchmark 2 (Liu et al. 2023, RIS-free reduction: MODEL 12)
  - genie
  - {name: "ckpt:../../../checkpoints/urban_4lane/voi_maddpg.pt", optional: true}   # the learned policy, once trained
# metrics: not named, so every numeric metric of metrics.json is a column of results.* (new ones included)
plot: [ttc_mean_s, crb_theta_mean_rad2, crb_d_mean_m2, cr_ratio]
studies:
  cavs:
    title: "(a, b) number of CAVs, about 30 HDVs"
    axes:
      n_cav:
        label: "CAVs in the network (nominal)"
        values:
          - {value: 30, set: {route_files: [../demand_cav30_hdv30.rou.xml]}}
          - {value: 70, set: {route_files: [../demand_cav70_hdv30.rou.xml]}}
          - {value: 130, set: {route_files: [../demand_cav130_hdv30.rou.xml]}}
          - {value: 280, set: {route_files: [../demand_cav280_hdv30.rou.xml]}}
  hdvs:
    title: "(c, d) number of HDVs, about 30 CAVs"
    axes:
      n_hdv:
        label: "HDVs in the network (nominal)"
        values:
          - {value: 30, set: {route_files: [../demand_cav30_hdv30.rou.xml]}}
          - {value: 70, set: {route_files: [../demand_cav30_hdv70.rou.xml]}}
          - {value: 130, set: {route_files: [../demand_cav30_hdv130.rou.xml]}}
          - {value: 280, set: {route_files: [../demand_cav30_hdv280.rou.xml]}}
  rsus:
    title: "(e, f) number of RSUs, high density"
    axes:
      n_rsu:
        label: "RSUs along the 1 km arterial"
        values:
          - {value: 1, set: {traffic.rsu_mode: yaml, traffic.rsus: [{x_m: 500, y_m: 20, axis_deg: 0, height_m: 15}]}}
          - {value: 2, set: {traffic.rsu_mode: yaml, traffic.rsus: [{x_m: 250, y_m: 20, axis_deg: 0, height_m: 15}, {x_m: 750, y_m: -20, axis_deg: 0, height_m: 15}]}}
          - {value: 4, set: {traffic.rsu_mode: yaml, traffic.rsus: [{x_m: 125, y_m: 20, axis_deg: 0, height_m: 15}, {x_m: 375, y_m: -20, axis_deg: 0, height_m: 15}, {x_m: 625, y_m: 20, axis_deg: 0, height_m: 15}, {x_m: 875, y_m: -20, axis_deg: 0, height_m: 15}]}}
          - {value: 6, set: {traffic.rsu_mode: yaml, traffic.rsus: [{x_m: 83.3, y_m: 20, axis_deg: 0, height_m: 15}, {x_m: 250, y_m: -20, axis_deg: 0, height_m: 15}, {x_m: 416.7, y_m: 20, axis_deg: 0, height_m: 15}, {x_m: 583.3, y_m: -20, axis_deg: 0, height_m: 15}, {x_m: 750, y_m: 20, axis_deg: 0, height_m: 15}, {x_m: 916.7, y_m: -20, axis_deg: 0, height_m: 15}]}}
          - {value: 8, set: {traffic.rsu_mode: yaml, traffic.rsus: [{x_m: 62.5, y_m: 20, axis_deg: 0, height_m: 15}, {x_m: 187.5, y_m: -20, axis_deg: 0, height_m: 15}, {x_m: 312.5, y_m: 20, axis_deg: 0, height_m: 15}, {x_m: 437.5, y_m: -20, axis_deg: 0, height_m: 15}, {x_m: 562.5, y_m: 20, axis_deg: 0, height_m: 15}, {x_m: 687.5, y_m: -20, axis_deg: 0, height_m: 15}, {x_m: 812.5, y_m: 20, axis_deg: 0, height_m: 15}, {x_m: 937.5, y_m: -20, axis_deg: 0, height_m: 15}]}}
