# Robust tuning of the fully tuned RBFN (weights, centres and widths)
# on the linear path under the hardware profile: every trial on five conditions, judged on
# thirteen held-out points. Beside the other controllers' robust specs in this folder: the
# same budget, conditions, held-out set, objective, constraint, seed and sampler; the
# parameters and their ranges those of ../linear_rbfn_tuned_full.yaml. docs/tuning.md#robust-tuning.
#   drake-rbfn tune robust/linear_rbfn_tuned_full --workers 2 \
#       --out out/tuning_robust/linear_rbfn_tuned_full
#   (all eight: python scripts/robust_tuning_studies.py)
name: robust_linear_rbfn_tuned_full
base: linear_rbfn_tuned_full
parameters:
  - {path: controller.Lambda, low: 1.0, high: 50.0, log: true}     # 1/s, both joints (hand: 6)
  - {path: "controller.K[0]", low: 1.0, high: 100.0, log: true}    # N m s/rad (hand: 15)
  - {path: "controller.K[1]", low: 1.0, high: 100.0, log: true}    # N m s/rad (hand: 15)
  - {path: controller.rbfn.learning_rate_weights, low: 10.0, high: 100000.0, log: true}  # (1000)
  - {path: controller.rbfn.leakage_weights, low: 1.0e-5, high: 0.1, log: true}  # kappa_W (0.001)
  # the lattice spacing 0.5; inside the projection's [sigma_min, sigma_max] = [0.2, 1.0]
  - {path: controller.rbfn.initial_sigma, low: 0.2, high: 1.0, log: true}
  # the inputs' scales, rad/s and rad/s^2: the path's peak |v_d| and |a_d| (~0.1, ~0.05) / 4 to x 4
  - {path: "controller.rbfn.inputs[0].scale", low: 0.025, high: 0.4, log: true}  # v_d (0.1)
  - {path: "controller.rbfn.inputs[1].scale", low: 0.0125, high: 0.2, log: true}  # a_d (0.05)
  - {path: controller.rbfn.learning_rate_centres, low: 0.1, high: 10000.0, log: true}  # (100)
  - {path: controller.rbfn.learning_rate_sigmas, low: 0.1, high: 10000.0, log: true}  # (100)
  - {path: controller.rbfn.leakage_centres, low: 1.0e-4, high: 1.0, log: true}  # kappa_c (0.01)
  - {path: controller.rbfn.leakage_sigmas, low: 1.0e-4, high: 1.0, log: true}  # kappa_s (0.01)
objective:
  metric: ee_rms_error_norm_m   # m, RMS of |p - p_d| over [0.5 s, T]
  direction: minimize
constraints:
  # N m per joint: 1.25 x the paper CTC's peak applied torque on this path, 1.209, 1.907 N m,
  # measured with simulate(load_scenario("linear_ctc")) (SAP, 1 ms, 8 s): metrics
  # peak_applied_torque_Nm, rounded down. Under a profile: the actuators' limits instead.
  peak_applied_torque_Nm: [1.511, 2.383]
profile: hardware_observer       # the study's: every condition and held-out point's
duration_s: 3.0                  # s per run (the circle 1.5 laps, the line its first 3 s)
metric_window_start_s: 0.5       # s, metrics over [0.5 s, 3 s]
trials: 64                       # the same budget for every controller
batch_size: 2
seed: 0
startup_trials: 10
divergence: {max_ee_error_m: 0.05, check_period_s: 0.1}  # as the sweeps
# Every trial runs on the five conditions: the hardware profile (1 kHz, one sample of delay,
# 16-bit encoders, 25 N m limits, 1 kHz current loops; SAP at 0.25 ms) with the controller's
# observer and delay predictor (hardware_observer), and one step harsher on each factor the
# held-out set varies. The objective is the mean of the RMS error norm over them; under the
# profile the constraint is the actuators' limits (no commanded torque above 25 N m) on every
# condition.
conditions:
  - {label: profile}
  - {label: delay 2, overrides: {sensors.delay_samples: 2}}           # samples
  - {label: 14 bit, overrides: {"sensors.encoder_counts_per_rev": [16384]}}  # counts / rev
  # the controllers' model: every COM distance x 0.8 (the bases' 0.9)
  - {label: COM 0.8, overrides: {controller.nominal_com_scale: 0.8}}
  # the plant's friction x 1.5 (Fc 0.3 N m, Fv 2.2 N m s/rad) and a 1.5 N m step (1 N m)
  - label: plant x1.5
    overrides: {plant.friction.coulomb_Nm: 0.45, plant.friction.viscous_Nms: 3.3,
                plant.disturbance.magnitude_Nm: [1.5, 1.5]}
aggregate: {kind: mean}
# Judged after the study (the winner and the base's own gains), none of them a condition:
# harsher than the profile on the rate, the delay and the encoder, off-nominal on the model,
# the friction and the disturbance, and all at once.
held_out:
  - {label: 500 Hz, overrides: {controller.sample_period_s: 0.002}}   # s
  - {label: delay 3, overrides: {sensors.delay_samples: 3}}
  - {label: 12 bit, overrides: {"sensors.encoder_counts_per_rev": [4096]}}
  - label: 13 bit, delay 2
    overrides: {"sensors.encoder_counts_per_rev": [8192], sensors.delay_samples: 2}
  - label: 500 Hz, 14 bit
    overrides: {controller.sample_period_s: 0.002, "sensors.encoder_counts_per_rev": [16384]}
  - {label: COM 1.1, overrides: {controller.nominal_com_scale: 1.1}}  # the controllers' model
  - label: COM 0.8, delay 2
    overrides: {controller.nominal_com_scale: 0.8, sensors.delay_samples: 2}
  - {label: plant COM 1.1, overrides: {plant.com_scale: 1.1}}         # the robot's own COMs
  - label: friction x0.5                                              # N m, N m s/rad
    overrides: {plant.friction.coulomb_Nm: 0.15, plant.friction.viscous_Nms: 1.1}
  - label: friction x2
    overrides: {plant.friction.coulomb_Nm: 0.6, plant.friction.viscous_Nms: 4.4}
  - {label: disturbance x2, overrides: {plant.disturbance.magnitude_Nm: [2.0, 2.0]}}  # N m
  - {label: disturbance at 1 s, overrides: {plant.disturbance.start_time_s: 1.0}}    # s (2.5)
  - label: all off
    overrides: {sensors.delay_samples: 2, "sensors.encoder_counts_per_rev": [16384],
                controller.nominal_com_scale: 1.1, plant.friction.coulomb_Nm: 0.6,
                plant.friction.viscous_Nms: 4.4, plant.disturbance.magnitude_Nm: [2.0, 2.0],
                plant.disturbance.start_time_s: 1.0}
