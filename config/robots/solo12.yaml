# ODRI's Solo 12 quadruped from its published URDF (solo12.urdf, from example-robot-data;
# licence: LICENSE.example-robot-data) in its sagittal plane: the four abduction joints
# (HAA, about x) locked at 0, the base free in x, z and pitch, each leg's hip and knee
# (HFE, KFE, about +y as published) actuated. A bound step: from standing, the body and
# all four feet 0.1 m forward. Format: docs/robots.md.
name: solo12
urdf: solo12.urdf
description: ODRI Solo 12 quadruped, sagittal plane (abduction locked at 0)
base:
  type: planar
  link: base_link
  coordinates: [x, z, pitch]
locked: {FL_HAA: 0.0, FR_HAA: 0.0, HL_HAA: 0.0, HR_HAA: 0.0}
actuated:                      # the ODRI actuator module's peak torque (the URDF says 1000)
  - {joint: FL_HFE, effort: 2.7}
  - {joint: FL_KFE, effort: 2.7}
  - {joint: FR_HFE, effort: 2.7}
  - {joint: FR_KFE, effort: 2.7}
  - {joint: HL_HFE, effort: 2.7}
  - {joint: HL_KFE, effort: 2.7}
  - {joint: HR_HFE, effort: 2.7}
  - {joint: HR_KFE, effort: 2.7}
joint_bounds:                  # the URDF's are +-10 rad: the knees bend their standing way
  FL_HFE: [-1.6, 1.6]
  FR_HFE: [-1.6, 1.6]
  HL_HFE: [-1.6, 1.6]
  HR_HFE: [-1.6, 1.6]
  FL_KFE: [-2.8, 0.0]
  FR_KFE: [-2.8, 0.0]
  HL_KFE: [0.0, 2.8]
  HR_KFE: [0.0, 2.8]
contacts:                      # point feet at the FOOT frames (the foot spheres' centres)
  - {name: FL, link: FL_FOOT, point: [0.0, 0.0, 0.0]}
  - {name: FR, link: FR_FOOT, point: [0.0, 0.0, 0.0]}
  - {name: HL, link: HL_FOOT, point: [0.0, 0.0, 0.0]}
  - {name: HR, link: HR_FOOT, point: [0.0, 0.0, 0.0]}
display:                       # keypoints left out: every link, the legs hanging from the body
  shape: cube
  scale: [0.4, 0.2, 0.06]
study:
  sigma_field: height_sigma
  sigma_label: sigma_phi (m)
  height_offsets: [-0.01, 0.0, 0.01]
scenario:
  duration: 0.4
  knots: 21
  # q = (x, z, pitch, FL_HFE, FL_KFE, FR_HFE, FR_KFE, HL_HFE, HL_KFE, HR_HFE, HR_KFE):
  # the published standing pose (HFE +-0.8, KFE -+1.6), the feet on the ground
  initial_state: [0.0, 0.22294614699109291, 0.0, 0.8, -1.6, 0.8, -1.6, -0.8, 1.6, -0.8, 1.6,
                  0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  goal_state:    [0.1, 0.22294614699109291, 0.0, 0.8, -1.6, 0.8, -1.6, -0.8, 1.6, -0.8, 1.6,
                  0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  state_weights: [10.0, 10.0, 10.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
                  0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
  control_weights: [0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
  terrain:
    height_mean: 0.0
    height_sigma: 0.0
    friction_mean: 1.0
    friction_sigma: 0.0
  erm_weight: 1.0e3
  force_units: force
  distance_scale: 1.0
  initial_guess: linear
  reference:
    relaxation_schedule: [1.0e-1, 1.0e-2, 1.0e-3, 0.0]
  erm:
    default_handling: erm-distance
    relaxation_schedule: [0.0]
    sigma_sweep: [1.0e-3, 5.0e-3]
  worst_case:
    frictions: [0.5, 1.0]
  solver: {}
