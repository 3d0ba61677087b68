# config/robots/leg.yaml's leg from a URDF written the way vendors publish theirs
# (published_style_leg.urdf): its abduction joint locked at 0, its hip angle of the other
# sign (axis +y). Used by test/robots/test_urdf.py.
name: published_style_leg
urdf: published_style_leg.urdf
base:
  type: planar
  link: hip
  coordinates: [z]
  names: [slider_z]
locked: {hip_abduction: 0.0}
actuated:
  - {joint: hip_pitch, control: tau_hip, effort: 60.0}     # continuous: no URDF effort
  - {joint: knee_pitch, control: tau_knee}
joint_bounds:
  hip_pitch: [-1.5, 1.5]
contacts:
  - {name: foot, link: foot, point: [0.0, 0.0, 0.0]}
display:
  shape: cube
  scale: [0.2, 0.1, 0.1]
scenario:
  duration: 0.6
  knots: 16
  # leg.yaml's states with the hip angle of the other sign
  initial_state: [0.8, -0.4345443493571061, -1.2397845987056018, 0.0, 0.0, 0.0]
  goal_state:    [0.8, -0.8052402493484956, -1.2397845987056018, 0.0, 0.0, 0.0]
  state_weights: [10.0, 1.0, 1.0, 0.1, 0.1, 0.1]
  control_weights: [0.01, 0.01]
  terrain: {height_mean: 0.0, height_sigma: 0.0, friction_mean: 1.0, friction_sigma: 0.0}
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
