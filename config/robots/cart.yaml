# The contact-driven cart (erm_planner/robots/cart.py) from its URDF. Format: docs/robots.md.
name: cart_urdf
urdf: cart.urdf
plane: x-z
base:
  type: fixed                  # the URDF's root link 'world' is the world; the cart is joint x
actuated:
  - {joint: theta1, control: tau1}   # effort 2500 N m from the URDF
  - {joint: theta2, control: tau2}
contacts:
  - {name: tip, link: link2, point: [0.0, 0.0, -1.0]}
display:
  shape: cube
  scale: [0.3, 0.3, 0.15]
  keypoints: [cart, link2, tip]      # pivot, elbow, tip
scenario: ../cart.yaml
study:
  sigma_field: height_sigma
  sigma_label: sigma_phi (m)
  height_offsets: [-0.05, -0.025, 0.0, 0.025, 0.05]
