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
# the closed-loop TVLQR's Q: the cart's x (unactuated, corrected only through the tip's
# contact) weighted like theta1; with the planner's weight 1 the controller lets x drift
tracking_state_weights: [100.0, 100.0, 10.0, 10.0, 100.0, 10.0]
control_limits: [2500.0, 2500.0]  # N m, |u_i| <= limit as a bound on u: a guard against
                                  # runaway plans, far above what the plans use
terrain:
  height_mean: 0.0
  height_sigma: 0.0      # m; see distance_scale
  friction_mean: 0.5
  friction_sigma: 0.0
erm_weight: 1.0e5
force_units: force
# The dynamics defect in momentum form (optimization/transcription.py): the cart's x is
# cyclic, so its momentum changes only by the contact impulse. In the paper's velocity
# form a fast-swinging plan gains horizontal momentum with no contact at all, which no
# simulator at a finer step and no controller reproduces (docs/replay-and-study.md).
dynamics: momentum
# m/s, rad/s: a joint may turn at most 0.2 rad per knot, so the plan's motion is resolved
# by its time grid (unbounded, the optimizer swings the links far faster and moves the
# cart through the discretization's position error instead)
velocity_limits: [100.0, 10.0, 10.0]
# The authors' code scaled phi by 10 inside the ERM term, so their sigma was in units
# of 0.1 m. sigma_phi stays in metres at every interface and is scaled the same way
# internally: their sigma = 0.1 is height_sigma = 0.01 m here.
distance_scale: 10.0
initial_guess: linear
reference:
  relaxation_schedule: [0.0]
  # The authors' chain (GTLIDAR/RobustContactERM, examples/ContactDrivenCart/Revisions/
  # Timed): Feasible/ContactCart_DistanceScaled_Feasible.m (no running cost, nlcc_mode 2:
  # complementarity through slack variables, linear-interpolation guess), then
  # Optimal/ContactCart_DistanceScaled_Joint1Penalty_Optimal.m (the running cost,
  # warm-started from it, same options); each ERM starts from the optimal plan.
  # "proximal": SNOPT reaches the feasible point by minimum-norm steps from the guess;
  # IPOPT with no objective at all ends anywhere in the feasible set, so the feasibility
  # stage here is the projection of the guess onto the feasible set (a proximal term).
  # This chain reaches a lower-cost plan than a plain strict solve from the guess; the
  # faster chains tried land at other optima, some far costlier on varied requests
  # (docs/notebook/performance.md), so this one is the default.
  pipeline:
    - label: feasible
      handling: slack
      running_cost: false
      proximal: 1.0
    - label: optimal
      handling: slack
erm:
  default_handling: erm-distance
  # The distance ERM starts from the reference, a converged plan, so IPOPT's barrier
  # starts small there (mu = 1e-6) and is lowered monotonically (formulation:
  # warm-barrier, the paper's complementarity NLP); the adaptive default first moves mu
  # up, away from the start. The same optima or cheaper ones in fewer iterations.
  # formulation: complementarity (or penalty) keeps IPOPT's default path.
  formulation: warm-barrier
  formulation_warm_start_solver:
    warm-barrier: {mu_strategy: monotone, mu_init: 1.0e-6}
  relaxation_schedule: [0.0]
  sigma_sweep: [1.0e-4, 3.1623e-4, 1.0e-3, 3.1623e-3, 1.0e-2, 3.1623e-2, 1.0e-1]   # m (= paper's logspace(-3, 0, 7) / 10)
worst_case:
  frictions: [0.3, 0.7]
solver: {}
