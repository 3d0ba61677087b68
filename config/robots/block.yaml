# The sliding block (erm_planner/robots/block.py) from its URDF: the same model, derived by
# adam-robotics from block.urdf instead of by hand. Format: docs/robots.md.
name: block_urdf
urdf: block.urdf
plane: x-z
base:
  type: planar
  link: block
  coordinates: [x, z]          # no pitch: the block slides without rotating
actuated:
  - joint: x                   # the horizontal push acts on the base's x coordinate
    control: force_x
    effort: 2000.0             # N (config/block.yaml's control_limits)
contacts:
  - {name: bottom, link: block, point: [0.0, 0.0, -0.5]}
display:
  shape: cube
  scale: [1.0, 0.6, 1.0]
  keypoints: [block]
scenario: ../block.yaml        # the built-in block's scenario (its model key is replaced)
study:
  sigma_field: friction_sigma
  sigma_label: sigma_mu
  frictions: [0.3, 0.34444444444444444, 0.3888888888888889, 0.43333333333333335,
              0.4777777777777778, 0.5222222222222223, 0.5666666666666667, 0.6111111111111112,
              0.6555555555555556, 0.7]
