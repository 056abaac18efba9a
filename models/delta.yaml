# Delta robot (delta.urdf): translation (x, y, z) of the platform centre.
active_joints: [a1, a2, a3]
task:
  body: platform
  point_m: [0.04387862046, 0.0, 0.0]  # the centre: u_P from leg 1's wrist (the frame's origin)
  coordinates: [x, y, z]
# Centre at (0, 0, -1.1) m, elbows out (scripts/make_mechanism_models.py delta_reference).
reference_positions:
  a1: [0.066552]
  e1: [0.476313, 0.0]
  w1: [0.0, 0.542866]
  a2: [0.066552]
  e2: [0.476313, 0.0]
  w2: [0.0]
  a3: [0.066552]
  e3: [0.476313, 0.0]
  w3: [0.0]
singularity_margins:
  type1: 0.002
  type2: 0.002
