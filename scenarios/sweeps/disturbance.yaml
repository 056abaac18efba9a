# Disturbance rejection: the step disturbance d_a (the same on both active joints; the paper
# uses 1 N m from 2.5 s) from 0 to 16 N m, starting at 2.5 s or 5 s, for the paper's three
# controllers on the circle (10 s each).
#   drake-rbfn sweep disturbance --out out/sweeps/disturbance
bases: [circle_ctc, circle_weights, circle_full]
grid:
  - path: plant.disturbance.magnitude_Nm
    values: [0.0, 1.0, 2.0, 4.0, 8.0, 16.0]   # N m, a number fills both joints
  - path: plant.disturbance.start_time_s
    values: [2.5, 5.0]                        # s
divergence:
  max_ee_error_m: 0.05        # m
  check_period_s: 0.1         # s
plot:
  x: plant.disturbance.magnitude_Nm   # the line: median over the start times, band: min-max
  y: ee_rms_error_norm_m
