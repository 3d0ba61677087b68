# Footed single-legged hopper (paper section V-C). Standing pose: base 1.5 m high,
# hip = acos(0.75), knee = -2 hip, ankle = pi/2 + hip, so toe and heel touch z = 0
# (the paper's rounded angles 0.723, -1.445, 2.294 would put them 0.1-0.5 mm below).
model: hopper
duration: 3.0
knots: 101
initial_state: [0.0, 1.5, 0.7227342478, -1.4454684956, 2.2935305746, 0.0, 0.0, 0.0, 0.0, 0.0]
goal_state:    [4.0, 1.5, 0.7227342478, -1.4454684956, 2.2935305746, 0.0, 0.0, 0.0, 0.0, 0.0]
state_weights: [1.0, 10.0, 10.0, 100.0, 100.0, 1.0, 1.0, 1.0, 1.0, 1.0]
control_weights: [0.01, 0.01, 0.01]
control_limits: [1000.0, 1000.0, 1000.0]  # hip, knee, ankle; |u_i| <= limit as a bound on u:
                                          # a guard against runaway plans, far above what
                                          # the plans use
terrain:
  height_mean: 0.0
  height_sigma: 0.0
  friction_mean: 0.5
  friction_sigma: 0.0
erm_weight: 1.0e4
force_units: impulse     # the authors' hopper used contact impulses (N*s per knot)
distance_scale: 1.0
initial_guess: zeros
reference:
  relaxation_schedule: [10.0, 1.0, 0.1, 0.01, 1.0e-3, 1.0e-4, 0.0]   # Scholtes relaxation, ends strict
  # The faster schedules and multiplier warm starts tried end at other strict optima, and
  # the ERMs started from them fail more often over varied requests
  # (docs/notebook/performance.md), so the reference keeps this schedule, stage by stage
  # from the previous stage's primal point only.
erm:
  default_handling: erm-combined
  # the sliding complementarity that stays enforced is relaxed again and re-tightened
  # from the reference: IPOPT stalls when it is strict from the start
  relaxation_schedule: [1.0e-2, 1.0e-4, 0.0]
  sigma_sweep: [0.05, 0.28, 0.5]
  friction_sigma: 0.01
  # when the chain above ends without converging (IPOPT's restoration phase fails or
  # max_iter in its strict stage on some requests), it runs once more from the reference
  # with its multipliers, a small monotone barrier and small warm-start pushes: a path
  # that converges where the default one does not, at a higher cost where both converge,
  # hence a second try rather than the default
  fallback_solver: {mu_strategy: monotone, mu_init: 1.0e-6,
                    warm_start_bound_push: 1.0e-6, warm_start_bound_frac: 1.0e-6,
                    warm_start_slack_bound_push: 1.0e-6, warm_start_slack_bound_frac: 1.0e-6,
                    warm_start_mult_bound_push: 1.0e-6}
worst_case:
  frictions: [0.3, 0.7]
solver: {}
