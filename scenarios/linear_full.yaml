# Le & Kang 2014, Figs 7-11: linear path, proposed controller, fully tuned RBFNs.
trajectory:
  kind: linear
  start_m: [0.04, 0.2]        # m
  end_m: [0.088, 0.136]       # m
  travel_time_s: 8.0          # s, quintic time scaling
initial_point_m: [0.039, 0.201]  # m, at rest (docs/scenario.md#linear-path: the printed 0.251 read as a typo)
duration_s: 8.0
controller:
  kind: rbfn_full
  Lambda: [6.0, 6.0]          # 1/s
  K: [15.0, 15.0]             # N m s/rad
  rbfn:
    learning_rate_weights: [0.05, 0.05]    # Gamma1
    learning_rate_centres: [0.05, 0.05]    # Gamma2
    learning_rate_sigmas: [0.01, 0.01]     # Gamma3
