# ODRI's Bolt biped from its published URDF (bolt.urdf, from example-robot-data; licence:
# LICENSE.example-robot-data) in its sagittal plane: both abduction joints (HAA, about x)
# locked at 0, the base free in x, z and pitch, each leg's hip and knee (HFE, KFE, about
# +y as published) actuated, point feet. One step: the left foot swings from 5 cm behind
# the body to 15 cm ahead of where it started while the body moves 0.1 m forward (the
# goal is the start mirrored, the legs' roles swapped). Format: docs/robots.md.
name: bolt
urdf: bolt.urdf
description: ODRI Bolt biped, sagittal plane (abduction locked at 0)
base:
  type: planar
  link: base_link
  coordinates: [x, z, pitch]
locked: {FL_HAA: 0.0, FR_HAA: 0.0}
actuated:                      # the ODRI actuator module's peak torque (the URDF says 1000)
  - {joint: FL_HFE, effort: 2.7}
  - {joint: FL_KFE, effort: 2.7}
  - {joint: FR_HFE, effort: 2.7}
  - {joint: FR_KFE, effort: 2.7}
joint_bounds:                  # the URDF's are +-10 rad: the knees bend their standing way
  FL_HFE: [-1.6, 1.6]
  FR_HFE: [-1.6, 1.6]
  FL_KFE: [-2.8, 0.0]
  FR_KFE: [-2.8, 0.0]
contacts:                      # point feet at the FOOT frames
  - {name: left_foot, link: FL_FOOT, point: [0.0, 0.0, 0.0]}
  - {name: right_foot, link: FR_FOOT, point: [0.0, 0.0, 0.0]}
display:                       # keypoints left out: every link, both legs from the body
  shape: cube
  scale: [0.1, 0.2, 0.1]
study:
  sigma_field: height_sigma
  sigma_label: sigma_phi (m)
  height_offsets: [-0.01, 0.0, 0.01]
scenario:
  duration: 0.5
  knots: 21
  # q = (x, z, pitch, FL_HFE, FL_KFE, FR_HFE, FR_KFE): the body 0.30 m up, the feet on the
  # ground at x = -0.05 (left) and +0.05 (right); at the goal at +0.15 (left), +0.05
  initial_state: [0.0, 0.3, 0.0, 1.031832039899568, -1.6856743334625182, 0.6538422935629525,
                  -1.685674333462521, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  goal_state:    [0.1, 0.3, 0.0, 0.6538422935629509, -1.6856743334625184, 1.031832039899568,
                  -1.6856743334625182, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  state_weights: [10.0, 10.0, 10.0, 1.0, 1.0, 1.0, 1.0, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1]
  control_weights: [0.1, 0.1, 0.1, 0.1]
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
