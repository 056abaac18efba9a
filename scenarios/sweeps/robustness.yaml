# Robustness: every controller on both paths, one factor at a time around the nominal case
# (the bases as they are: the controllers' model at COM factor 0.9, Coulomb friction 0.3 N m,
# a 1 N m step disturbance from 2.5 s, the paths at their own speed). Each controller keeps its
# one configuration at every point (Slotine-Li's theta_hat(0) from the mismatched model; its
# friction columns keep their tanh width 0.02 rad/s and its bias bound 2 N m). 17 runs per base
# (the nominal once), 204 in all, 1895 simulated seconds: on two workers about 15-18 min (wall
# time per simulated second ~0.4 s for CTC, ~1 s for the other controllers, ~1.4 s for the
# tuned networks' full-tuning variants).
# summary.png: a panel per factor and path, one line per controller; summary.md: the table.
#   drake-rbfn sweep robustness --out out/sweeps/robustness --workers 2
bases: [linear_ctc, linear_weights, linear_full, linear_rbfn_tuned, linear_rbfn_tuned_full,
        linear_slotine_li, circle_ctc, circle_weights, circle_full, circle_rbfn_tuned,
        circle_rbfn_tuned_full, circle_slotine_li]
one_at_a_time:
  - path: controller.nominal_com_scale   # the controllers' model (the plant's is 1)
    values: [0.5, 0.7, 0.9, 1.0, 1.2, 1.5]
  - path: plant.friction.coulomb_Nm      # N m, x0 to x2 of the nominal 0.3
    values: [0.0, 0.15, 0.3, 0.45, 0.6]
    zip_with:  # the tanh width x1.5 and x2 with it above the nominal, so that Fc / eps (the
      # stick-regime slope that bounds the plant's explicit 1 ms friction step: < 28.6 N m s/rad
      # on the circle) stays the nominal 15 N m s/rad; the same friction at |v| >> eps = 0.02
      - {path: plant.friction.sign_width_rad_s, values: [1.0, 1.0, 1.0, 1.5, 2.0], relative: true}
  - path: plant.disturbance.magnitude_Nm # N m on both active joints, from 2.5 s
    values: [0.0, 1.0, 2.0, 3.0]
  - path: trajectory.speed_factor        # the same motion time-scaled, p_f(t) = p_1(f t):
    values: [0.5, 0.8, 1.0, 1.25, 2.0]   # circle 5 laps, the line once, in duration_s / f
    zip_with:
      - {path: duration_s, values: [2.0, 1.25, 1.0, 0.8, 0.5], relative: true}
divergence:
  max_ee_error_m: 0.05        # m
  check_period_s: 0.1         # s
plot:
  y: ee_rms_error_norm_m      # RMS of |p - p_d| over [0.5 s, T], shown in mm
