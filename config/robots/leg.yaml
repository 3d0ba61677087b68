# A robot that exists only as a URDF (leg.urdf): a two-link leg on a vertical slider takes
# a step, its point foot from x = -0.15 m to x = +0.15 m under a hip held 0.8 m high by the
# leg itself (the slider is passive; the hip dips while the foot is in the air).
# Format: docs/robots.md.
name: leg
urdf: leg.urdf
plane: x-z
description: two-link leg on a vertical slider
base:
  type: planar
  link: hip
  coordinates: [z]             # the vertical slider: no x, no pitch
  names: [slider_z]
actuated:                      # effort limits (60 N m) and joint limits from the URDF
  - {joint: hip_pitch, control: tau_hip}
  - {joint: knee_pitch, control: tau_knee}
contacts:
  - {name: foot, link: foot, point: [0.0, 0.0, 0.0]}
display:
  shape: cube
  scale: [0.2, 0.1, 0.1]
  keypoints: [hip, shank, foot]      # hip, knee, foot: the leg's polyline
study:
  sigma_field: height_sigma
  sigma_label: sigma_phi (m)
  height_offsets: [-0.02, 0.0, 0.02]
  clearance: {file: leg_foot_height.png, ylabel: foot height (m)}
scenario:                      # inline, the keys of config/<robot>.yaml
  duration: 0.6
  knots: 16
  # q = (slider_z, hip_pitch, knee_pitch): foot on the ground at x = -0.15 and x = +0.15
  initial_state: [0.8, 0.4345443493571061, -1.2397845987056018, 0.0, 0.0, 0.0]
  goal_state:    [0.8, 0.8052402493484956, -1.2397845987056018, 0.0, 0.0, 0.0]
  state_weights: [10.0, 1.0, 1.0, 0.1, 0.1, 0.1]
  control_weights: [0.01, 0.01]
  terrain:
    height_mean: 0.0
    height_sigma: 0.0
    friction_mean: 1.0       # grippy floor: the foot lifts ~2.5 cm (at 0.5 it slides across)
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
    sigma_sweep: [1.0e-3, 1.0e-2]
  worst_case:
    frictions: [0.3, 0.7]
  solver: {}
