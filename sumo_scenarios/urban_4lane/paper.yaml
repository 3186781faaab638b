# Paper-scale settings for urban_4lane (seed paper Table I; MODEL 3): 4 RSUs (POIs in rsus.add.xml), M = 32,
# K = 64, T = 10, Δ = 0.1 s. The high-density demand holds about 300 vehicles once the network has filled, which
# takes about two minutes of simulated time: the warm-up runs SUMO alone for that long before measuring.
time:
  warmup_s: 120
  duration_s: 60
radio:
  n_antennas: 32
  n_resource_units: 64
agents:
  policy: voi
