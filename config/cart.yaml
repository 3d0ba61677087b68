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
control_limits: [2500.0, 2500.0]  # N m; the reference and ERM plans use at most ~230 / ~485 N m
                 # (|u_i| <= limit: a variable bound of u; loose, so no default plan meets it)
terrain:
  height_mean: 0.0
  height_sigma: 0.0      # m; see distance_scale
  friction_mean: 0.5
  friction_sigma: 0.0
erm_weight: 1.0e5
force_units: force
# The dynamics defect in momentum form (optimization/transcription.py): the cart's x is
# cyclic, so its momentum changes only by the contact impulse. In the paper's velocity
# form a plan at ~100 rad/s gains horizontal momentum with no contact at all (21 kg m/s
# in one knot), which no simulator at a finer step and no controller reproduces
# (docs/replay-and-study.md, "Closed loop").
dynamics: momentum
# m/s, rad/s: a joint may turn at most 0.2 rad per knot, so the plan's motion is resolved
# by its time grid (unbounded, the optimizer swings the links at 500 rad/s and moves the
# cart through the discretization's position error instead)
velocity_limits: [100.0, 10.0, 10.0]
# The authors' code scaled phi by 10 inside the ERM term, so their sigma was in units
# of 0.1 m. We keep sigma_phi in metres at every interface and apply the same scaling
# internally: their sigma = 0.1 is our height_sigma = 0.01 m.
distance_scale: 10.0
initial_guess: linear
reference:
  relaxation_schedule: [0.0]
  # The authors' chain (GTLIDAR/RobustContactERM, examples/ContactDrivenCart/Revisions/
  # Timed): Feasible/ContactCart_DistanceScaled_Feasible.m (no running cost, nlcc_mode 2:
  # complementarity through slack variables, linear-interpolation guess), then
  # Optimal/ContactCart_DistanceScaled_Joint1Penalty_Optimal.m (the running cost,
  # warm-started from it, same options); each ERM starts from the optimal plan.
  # "proximal": SNOPT reaches the feasible point by minimum-norm steps from the guess
  # (8 s in their report); IPOPT with no objective at all ends anywhere in the feasible
  # set (cost 21746 after the optimal stage, mean tip distance 0.32 m), so the
  # feasibility stage here is the projection of the guess onto the feasible set.
  # Measured (docs/replay-and-study.md, "Solve pipelines"): cost 9290 at 0.683 m mean tip
  # distance, against 15982 at 0.626 m for the plain strict solve from the guess.
  # Faster chains (the feasibility stage stopped early or at max_iter, other proximal
  # weights, mu oracles, strict handling, coarse to fine from 51 knots: x0.2-0.5 of the
  # iterations): each lands at other optima, on the varied requests some far costlier
  # ones (+57-190 %), ERMs included (docs/performance.md, "Cart"; bench/cart_speed.py
  # --reference-family --candidates ...). Even cut 37 iterations before its end, at the
  # same objective to 8 digits, the projection leads to +4.5 %.
  pipeline:
    - label: feasible
      handling: slack
      running_cost: false
      proximal: 1.0
    - label: optimal
      handling: slack
erm:
  default_handling: erm-distance
  # The distance ERM starts from the reference (a converged plan), so IPOPT's barrier
  # starts small there, mu = 1e-6, and is lowered monotonically (formulation:
  # warm-barrier, the paper's complementarity NLP; the adaptive default moves mu up from
  # the start point first). Measured from the shipped reference (docs/performance.md,
  # "Cart"): the same cost at six of the seven sweep sigmas, 7.7 % lower at 0.1 m, and
  # 885 instead of 1492 IPOPT iterations over the sweep (0.1 m: 344 instead of 1007).
  # formulation: complementarity (or penalty) keeps IPOPT's default path, for comparison.
  formulation: warm-barrier
  formulation_warm_start_solver:
    warm-barrier: {mu_strategy: monotone, mu_init: 1.0e-6}
  relaxation_schedule: [0.0]
  sigma_sweep: [1.0e-4, 3.1623e-4, 1.0e-3, 3.1623e-3, 1.0e-2, 3.1623e-2, 1.0e-1]   # m (= paper's logspace(-3, 0, 7) / 10)
worst_case:
  frictions: [0.3, 0.7]
solver: {}
