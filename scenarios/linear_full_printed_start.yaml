# Variant of linear_full from the start point as printed in the paper, (0.039, 0.251) m.
trajectory:
  kind: linear
  start_m: [0.04, 0.2]        # m
  end_m: [0.088, 0.136]       # m
  travel_time_s: 8.0          # s, quintic time scaling
initial_point_m: [0.039, 0.251]  # m, as printed in the paper (see docs/scenario.md#linear-path)
duration_s: 8.0
controller:
  kind: rbfn_full
  Lambda: [6.0, 6.0]          # 1/s
  K: [15.0, 15.0]             # N m s/rad
  rbfn:
    learning_rate_weights: [0.05, 0.05]    # Gamma1
    learning_rate_centres: [0.05, 0.05]    # Gamma2
    learning_rate_sigmas: [0.01, 0.01]     # Gamma3
