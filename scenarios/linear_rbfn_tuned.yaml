# Line of linear_ctc / linear_weights with a network designed for the uncertainty it must
# cancel (docs/reproduction.md): weights-only gradient law on the desired joint velocity and
# acceleration (where friction and the model error live) plus a bias unit (the disturbance),
# with a leakage constant of its own instead of the paper's |r| W at the learning rate.
# Measured (SAP, 1 ms): RMS end-effector error norm 0.0107 mm against linear_ctc's 0.642 mm
# (60x lower), peak torque 1.26 / 1.26 N m against CTC's 1.21 / 1.91 N m.
trajectory:
  kind: linear
  start_m: [0.04, 0.2]        # m
  end_m: [0.088, 0.136]       # m
  travel_time_s: 8.0          # s, quintic time scaling
initial_point_m: [0.039, 0.201]  # m, at rest (docs/scenario.md#initial-state: the printed 0.251 read as a typo)
duration_s: 8.0
controller:
  kind: rbfn_weights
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
    learning_rate_centres: [0.0, 0.0]        # fixed (kind rbfn_weights)
    learning_rate_sigmas: [0.0, 0.0]
    leakage_weights: 0.001    # kappa_W
