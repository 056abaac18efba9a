# Planar 3-RRR (three_rrr.urdf): platform pose (x, y, phi) of its centre O.
active_joints: [a1, a2, a3]
task:
  body: platform
  point_m: [0.0, -0.1, 0.0]  # the centre O (the platform frame's origin is at C1)
  coordinates: [x, y, phi]
# O = (0, 0), phi = 0, every elbow counter-clockwise of its ray A_i -> C_i
# (scripts/make_mechanism_models.py three_rrr_reference).
reference_positions:
  a1: [-0.675132]
  b1: [-1.79133]
  c1: [2.466461]
  a2: [1.419264]
  b2: [-1.79133]
  a3: [3.513659]
  b3: [-1.79133]
singularity_margins:
  type1: 0.01
  type2: 0.01
