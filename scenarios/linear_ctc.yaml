# Le & Kang 2014, Figs 7-8: linear path, conventional computed torque controller (eq 57).
trajectory:
  kind: linear
  start_m: [0.04, 0.2]        # m
  end_m: [0.088, 0.136]       # m
  travel_time_s: 8.0          # s, quintic time scaling
initial_point_m: [0.039, 0.201]  # m, at rest (docs/scenario.md#linear-path: the printed 0.251 read as a typo)
duration_s: 8.0
controller:
  kind: ctc
  Kp: [6000.0, 6000.0]        # 1/s^2
  Kv: [200.0, 200.0]          # 1/s
