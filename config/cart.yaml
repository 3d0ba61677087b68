# Contact-driven cart with a double pendulum (paper section V-B).
# The boundary states put the pendulum tip on the terrain at x = 0 and x = 5 m
# (inverse kinematics, elbow forward; see erm_planner.models.cart_tip_state).
model: cart
duration: 1.0
knots: 101
initial_state: [0.0, 0.7227342478, -1.4454684956, 0.0, 0.0, 0.0]   # (x, theta1, theta2, velocities)
goal_state:    [5.0, 0.7227342478, -1.4454684956, 0.0, 0.0, 0.0]
state_weights: [1.0, 100.0, 10.0, 1.0, 100.0, 10.0]
control_weights: [1.0, 1.0]
control_limits: [2500.0, 2500.0]  # N m; the reference and ERM plans use at most ~230 / ~485 N m
                 # (|u_i| <= limit: a variable bound of u; loose, so no default plan meets it)
terrain:
  height_mean: 0.0
  height_sigma: 0.0      # m; see distance_scale
  friction_mean: 0.5
  friction_sigma: 0.0
erm_weight: 1.0e5
force_units: force
# The authors' code scaled phi by 10 inside the ERM term, so their sigma was in units
# of 0.1 m. We keep sigma_phi in metres at every interface and apply the same scaling
# internally: their sigma = 0.1 is our height_sigma = 0.01 m.
distance_scale: 10.0
initial_guess: linear
reference:
  relaxation_schedule: [0.0]
erm:
  default_handling: erm-distance
  relaxation_schedule: [0.0]
  sigma_sweep: [1.0e-4, 3.1623e-4, 1.0e-3, 3.1623e-3, 1.0e-2, 3.1623e-2, 1.0e-1]   # m (= paper's logspace(-3, 0, 7) / 10)
worst_case:
  frictions: [0.3, 0.7]
solver: {}
