# Model mismatch: the controllers' model (controller.nominal_com_scale, every COM distance
# times this factor; the paper uses 0.9) from 0.5 to 1.5 against the true plant (COM factor
# plant.com_scale = 1), for the paper's three controllers on the circle (10 s each).
#   drake-rbfn sweep mismatch --out out/sweeps/mismatch
bases: [circle_ctc, circle_weights, circle_full]
grid:
  - path: controller.nominal_com_scale
    range: {start: 0.5, stop: 1.5, num: 11}
divergence:
  max_ee_error_m: 0.05        # m: stop a run whose end-effector leaves the path by more
  check_period_s: 0.1         # s
plot:
  x: controller.nominal_com_scale
  y: ee_rms_error_norm_m      # RMS of |p - p_d| over [0.5 s, T], shown in mm
