# linear_rbfn_tuned with full tuning: the same network, inputs, weight law and gains, and the
# centres and widths adapting too (gradient law with leakage towards their initial values and
# projection). Kept beside the weights-only design to show what full tuning adds here.
trajectory:
  kind: linear
  start_m: [0.04, 0.2]        # m
  end_m: [0.088, 0.136]       # m
  travel_time_s: 8.0          # s, quintic time scaling
initial_point_m: [0.039, 0.201]  # m, at rest (docs/scenario.md#initial-state: the printed 0.251 read as a typo)
duration_s: 8.0
controller:
  kind: rbfn_full
  Lambda: [6.0, 6.0]          # 1/s
  K: [15.0, 15.0]             # N m s/rad
  rbfn:
    law: gradient
    inputs:                   # x = [v_d / 0.1 rad/s, a_d / 0.05 rad/s^2]: the path's range
      - {signal: v_d, scale: 0.1}
      - {signal: a_d, scale: 0.05}
    num_units: 25             # the 5 x 5 lattice of centre_grid (default) in x
    initial_sigma: 0.5        # the lattice spacing
    initial_weight: 0.0       # N m
    bias_unit: true
    learning_rate_weights: [1000.0, 1000.0]  # Gamma_W
    learning_rate_centres: [100.0, 100.0]  # Gamma_c (scripts/full_tuning_study.py)
    learning_rate_sigmas: [100.0, 100.0]   # Gamma_sigma
    leakage_weights: 0.001    # kappa_W
    leakage_centres: 0.01     # kappa_c, towards the initial lattice
    leakage_sigmas: 0.01      # kappa_sigma, towards the initial widths
    sigma_min: 0.2            # projection: widths in [0.2, 1.0] (normalised units)
    sigma_max: 1.0
    centre_bound: 1.5         # |c| <= 1.5: the lattice [-1, 1] plus half a width
    weight_bound: 100.0       # N m, ||W_i|| <= 100 (a safety net: the outputs need ~3 N m)
