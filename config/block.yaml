# Sliding block (paper section V-A; parameters from the authors' code).
# Units: SI. Forces are reported in newtons (force_units: force).
model: block
duration: 1.0            # s
knots: 101               # N, equal steps h = duration / (knots - 1)
initial_state: [0.0, 0.5, 0.0, 0.0]   # (x, z, vx, vz)
goal_state:    [5.0, 0.5, 0.0, 0.0]
state_weights: [1.0, 1.0, 1.0, 1.0]   # diagonal of Q, on (x - x_goal)
control_weights: [100.0]              # diagonal of R
control_limits: [2000.0]  # N, |u| <= limit as a bound on u: a guard against runaway plans,
                          # far above what the paper's plans push with, so none is bounded
terrain:
  height_mean: 0.0       # m, nominal terrain height
  height_sigma: 0.0      # m, standard deviation of the contact distance phi
  friction_mean: 0.5
  friction_sigma: 0.0    # standard deviation of the friction coefficient
# beta, the weight of the expected residual: 1e4 as in the script behind the paper's block
# sigma sweep (Fig. 3, Table I: PushBlock_Robust_MultipleSigma.m, contactCostMultiplier)
# and the paper's text. A larger beta (PlanRequest(erm_weight=1e6)) gives more robust
# mid-sigma plans at several times the IPOPT iterations.
erm_weight: 1.0e4
force_units: force       # contact forces in N; "impulse" uses N*s per knot
distance_scale: 1.0      # phi and sigma_phi are multiplied by this inside the ERM term
initial_guess: linear    # linear interpolation of the boundary states, or zeros
reference:
  relaxation_schedule: [0.0]          # strict complementarity
erm:
  default_handling: erm-friction
  # The ERM stage's sliding complementarity as an exact penalty (rho = 0.1 beta,
  # optimization/treatments/penalty.py): the same optima as the paper's constraint form
  # in far fewer IPOPT iterations; a plan short of the strict conditions is polished on
  # erm-friction. `formulation: complementarity` (or a request's contact_handling:
  # erm-friction) is the paper's form.
  formulation: penalty
  relaxation_schedule: [0.0]
  sigma_sweep: [1.0e-4, 3.1623e-4, 1.0e-3, 3.1623e-3, 1.0e-2, 3.1623e-2, 1.0e-1, 3.1623e-1, 1.0]
  # IPOPT options of the warm-started ERM stage, on top of solver: below.
  # bound_push/frac 1e-6: the start is the reference's plan, which sits on its bounds;
  #   IPOPT's default push (1e-2) moves it far off and costs thousands of iterations.
  # mu_strategy adaptive: the monotone barrier below is for cold starts; from a converged
  #   plan the adaptive one takes fewer iterations (mu_init is ignored under it).
  # tol 1e-7 (IPOPT's scaled overall error; the library's 1e-8): the stage stops at its
  #   optimum instead of wandering round it in a long line-search detour, at the same
  #   costs; constraint violation stays at constr_viol_tol 1e-8.
  warm_start_solver: {bound_push: 1.0e-6, bound_frac: 1.0e-6, mu_strategy: adaptive,
                      tol: 1.0e-7}
  # Start the ERM stage from the reference's multipliers too (IPOPT warm_start_init_point,
  # on the rows both NLPs share, by constraint group): fewer iterations at the sweep's
  # ends, the same optima.
  warm_start_multipliers: true
worst_case:
  frictions: [0.3, 0.3444, 0.3889, 0.4333, 0.4778, 0.5222, 0.5667, 0.6111, 0.6556, 0.7]
# IPOPT options of every block solve (erm.warm_start_solver adds to them for the ERM stage).
# mumps_scaling 8 (iterative row/column scaling): the default scaling leads MUMPS into
#   delayed pivots, several times slower per factorization on this NLP.
# bound_push/frac 1e-8: the initial guess, built on the sliding branch, already meets the
#   complementarity conditions, so it is kept close to its bounds.
# mu_strategy monotone from mu_init 1e-2 (IPOPT reads mu_init only under monotone): the
#   cold-started reference converges in fewer iterations, each without the adaptive
#   barrier's extra solves, to the same optima; the ERM stage sets adaptive again.
solver: {mumps_scaling: 8, bound_push: 1.0e-8, bound_frac: 1.0e-8, mu_strategy: monotone,
         mu_init: 1.0e-2}
