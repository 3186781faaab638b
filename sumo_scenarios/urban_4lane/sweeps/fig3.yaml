# Paper Fig. 3 (a-d): TTC and CRB against the number of antennas per RSU and the RSU transmit power budget.
# (Fig. 3 e-f, the KL divergence and the spacing error over training, come from a training run:
#  isac-cosim figures TRAINING_DIR.)
#   isac-cosim sweep sumo_scenarios/urban_4lane/sweeps/fig3.yaml --out sweeps/fig3 [--backend ray] [--resume]
# High density (demand_high, about 310 vehicles), 4 RSUs of rsus.add.xml; Table I: M = 32, 23 dBm.
name: fig3
title: "Fig. 3: TTC and CRB against antennas and transmit power (urban_4lane)"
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
  antennas:
    title: "(a, b) antennas per RSU"
    axes:
      radio.n_antennas: {label: "antennas per RSU M", values: [8, 16, 32, 64]}
  power:
    title: "(c, d) RSU transmit power budget"
    axes:
      radio.rsu_power_dbm: {label: "RSU transmit power [dBm]", values: [10, 15, 20, 23, 26, 30]}
