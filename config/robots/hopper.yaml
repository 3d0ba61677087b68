# The footed hopper (erm_planner/robots/hopper.py) from its URDF. Format: docs/robots.md.
name: hopper_urdf
urdf: hopper.urdf
plane: x-z
base:
  type: planar
  link: base
  coordinates: [x, z]          # the base is a point mass: no pitch
  names: [x, y]                # the coordinates' names in plans (the built-in hopper's)
actuated:                      # efforts (1000 N m) and joint limits from the URDF
  - {joint: hip, control: tau_hip}
  - {joint: knee, control: tau_knee}
  - {joint: ankle, control: tau_ankle}
contacts:
  - {name: toe, link: foot, point: [0.0, 0.0, -0.16666666666666666]}
  - {name: heel, link: foot, point: [0.0, 0.0, 0.16666666666666666]}
display:
  shape: sphere
  scale: [0.3, 0.3, 0.3]
  keypoints: [base, shank, foot, toe, heel, foot]   # base, knee, ankle, toe, heel, ankle
scenario: ../hopper.yaml
study:
  sigma_field: height_sigma
  sigma_label: sigma_phi (m)
  height_offsets: [-0.05, -0.025, 0.0, 0.025, 0.05]
  erm_scenario_fields: [friction_sigma]
