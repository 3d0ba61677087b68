# Sliding block (paper section V-A; parameters from the authors' code).
# Units: SI. Forces are reported in newtons (force_units: force).
model: block
duration: 1.0            # s
knots: 101               # N, equal steps h = duration / (knots - 1)
initial_state: [0.0, 0.5, 0.0, 0.0]   # (x, z, vx, vz)
goal_state:    [5.0, 0.5, 0.0, 0.0]
state_weights: [1.0, 1.0, 1.0, 1.0]   # diagonal of Q, on (x - x_goal)
control_weights: [100.0]              # diagonal of R
control_limits: [2000.0]  # N; the paper's plans push with at most ~375 N (ERM sigma 0.316; sigma 1: ~290 N)
                 # (|u_i| <= limit: a variable bound of u; loose, so no default plan meets it)
terrain:
  height_mean: 0.0       # m, nominal terrain height
  height_sigma: 0.0      # m, standard deviation of the contact distance phi
  friction_mean: 0.5
  friction_sigma: 0.0    # standard deviation of the friction coefficient
# beta: 1e4, as the script that made the paper's block sigma sweep (Fig. 3, Table I:
# PushBlock_Robust_MultipleSigma.m, contactCostMultiplier = 10000) and the paper's text.
# beta = 1e6 (`--erm-weight 1e6`, PlanRequest(erm_weight=1e6)) gives more robust mid-sigma
# plans than the paper's, at several times the IPOPT iterations.
erm_weight: 1.0e4
force_units: force       # contact forces in N; "impulse" uses N*s per knot
distance_scale: 1.0      # phi and sigma_phi are multiplied by this inside the ERM term
initial_guess: linear    # linear interpolation of the boundary states, or zeros
reference:
  relaxation_schedule: [0.0]          # strict complementarity
erm:
  default_handling: erm-friction
  # the sliding complementarity of the ERM stage as an exact penalty (rho = 0.1 beta,
  # optimization/treatments/penalty.py); plans that fall short of the strict conditions
  # are polished on erm-friction. The nine-sigma sweep: 1653 -> 377 IPOPT iterations at
  # the same optima (docs/performance.md); `formulation: complementarity` (or a request's
  # contact_handling: erm-friction) is the paper's form
  formulation: penalty
  relaxation_schedule: [0.0]
  sigma_sweep: [1.0e-4, 3.1623e-4, 1.0e-3, 3.1623e-3, 1.0e-2, 3.1623e-2, 1.0e-1, 3.1623e-1, 1.0]
  # IPOPT options for the warm-started ERM stage (on top of solver: below): keep the
  # reference's point close to its bounds (with the library's bound_push 1e-2, sigma 0.1
  # took >3000 iterations). mu_init (1e-2 from solver: below) does not matter here: under
  # mu_strategy adaptive IPOPT ignores it (the same iterations to the last digit with 1e-4,
  # 1e-3, 1e-2 or none)
  # mu_strategy adaptive: the reference's monotone barrier (solver: below) is for cold
  # starts; warm-started from a plan, the adaptive barrier takes 377 ERM iterations over
  # the sweep, the monotone one 847-1512 (docs/performance.md, "Fourth round")
  # tol 1e-7 (IPOPT's scaled overall error; the library's 1e-8): at 1e-8 the sigma
  # 0.0316 stage is converged to 2e-7 by iteration ~104, then lowers its Hessian
  # regularization, takes a step the line search cuts to 1e-6 of it and spends ~35
  # iterations returning to the same point; 1e-7 stops there. The sweep 395 -> 354
  # iterations (0.0316: 141 -> 105), the 16-request family 1955 -> 1912, every cost the
  # same to 2e-10 relative; constr_viol_tol stays 1e-8 (docs/performance.md, "Fifth round")
  warm_start_solver: {bound_push: 1.0e-6, bound_frac: 1.0e-6, mu_strategy: adaptive,
                      tol: 1.0e-7}
  # start the ERM stage from the reference's multipliers too (IPOPT warm_start_init_point;
  # the rows both NLPs share, by constraint group): sigma 1 71 -> 34 iterations, 1e-3
  # 16 -> 11; at 0.01-0.3 the counts move either way by up to 2x, same optima
  warm_start_multipliers: true
worst_case:
  frictions: [0.3, 0.3444, 0.3889, 0.4333, 0.4778, 0.5222, 0.5667, 0.6111, 0.6556, 0.7]
# IPOPT options for every block solve (erm.warm_start_solver adds to them for the ERM stage).
# MUMPS scaling 8 (iterative row/column scaling) avoids the delayed pivots that make the
# default scaling ~3x slower per factorization here, and the initial guess, built on the
# sliding branch, satisfies the complementarity conditions, so it is kept close to its
# bounds (bound_push/frac 1e-8 instead of 1e-2): block reference 45 -> 19 iterations,
# 0.55 -> 0.075 s (docs/performance.md). A monotone barrier from mu = 1e-2 (IPOPT's
# mu_init, which it reads only under mu_strategy monotone): the cold-started reference
# 19 -> 15 iterations, each without the adaptive barrier's extra solves (x0.65 in time),
# the same optima over 12 varied requests (one lower: 201 knots, -1.3 %); the ERM stage
# sets adaptive again (erm.warm_start_solver above)
solver: {mumps_scaling: 8, bound_push: 1.0e-8, bound_frac: 1.0e-8, mu_strategy: monotone,
         mu_init: 1.0e-2}
