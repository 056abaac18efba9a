# Le & Kang 2014, Figs 7-8: linear path, proposed controller tuning the output weights only.
trajectory:
  kind: linear
  start_m: [0.04, 0.2]        # m
  end_m: [0.088, 0.136]       # m
  travel_time_s: 8.0          # s, quintic time scaling
initial_point_m: [0.039, 0.201]  # m, at rest (docs/scenario.md#linear-path: the printed 0.251 read as a typo)
duration_s: 8.0
controller:
  kind: rbfn_weights
  Lambda: [6.0, 6.0]          # 1/s
  K: [15.0, 15.0]             # N m s/rad
  rbfn:
    learning_rate_weights: [0.01, 0.009]   # Gamma1 per joint
    learning_rate_centres: [0.0, 0.0]      # fixed in this variant
    learning_rate_sigmas: [0.0, 0.0]       # fixed in this variant
