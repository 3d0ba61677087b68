# Malformed and hostile PlanRequests, sent by test/ros/test_hostile_input.py through
# the planner node's ~/goal topic, ~/plan service and ~/plan_trajectory action.
#
# Each case: `request` (the YAML form `ros2 topic pub` takes; merged over `base`; the
# test sets request_id to "<channel>-<name>" unless the case fixes one), `code` (the
# PlannedTrajectory error code expected) and `field` (a name the error_msg must
# contain; defaults to the last part of the path in the `non_finite` matrix).
# `{repeat: X, count: N}` expands to N copies of X (a string when X is one).
#
# Message convention (PlanRequest.msg): an empty string, an empty array or a zero
# number means "scenario default" (config/<model>.yaml). So knots: 0, duration: 0,
# friction_mean: 0 (and -0.0) are not errors: the `zero-means-default` case shows it.
# An empty request_id is not an error either: the node assigns one ("req-N-xxxxxxxx")
# and the answer carries it (`empty-request-id`).
#
# Every case is built on a cheap problem (11 knots) so that one that wrongly passed
# validation would be answered NONE quickly and fail the test, not hang it.
base: {model: block, method: reference, knots: 11}

cases:
  # --- model / method / contact handling
  - {name: unknown-model, request: {model: blok}, code: UNKNOWN_MODEL, field: model}
  - {name: model-wrong-case, request: {model: BLOCK}, code: UNKNOWN_MODEL, field: model}
  - {name: model-non-ascii, request: {model: "blöck"}, code: UNKNOWN_MODEL, field: model}
  - {name: model-oversized, request: {model: {repeat: "b", count: 100000}},
     code: UNKNOWN_MODEL, field: model}
  - {name: unknown-method, request: {method: robust}, code: UNKNOWN_METHOD, field: method}
  - {name: unknown-contact-handling, request: {contact_handling: magic},
     code: UNKNOWN_METHOD, field: contact_handling}
  - {name: handling-does-not-fit-method,
     request: {method: reference, contact_handling: erm-friction},
     code: UNKNOWN_METHOD, field: contact_handling}

  # --- terrain: negative / absurd sigmas, friction mean <= 0, absurd heights
  - {name: negative-friction-sigma, request: {terrain: {friction_sigma: -0.1}},
     code: INVALID_TERRAIN, field: friction_sigma}
  - {name: negative-height-sigma, request: {terrain: {height_sigma: -1.0e-3}},
     code: INVALID_TERRAIN, field: height_sigma}
  - {name: absurd-friction-sigma, request: {terrain: {friction_sigma: 1.0e9}},
     code: INVALID_TERRAIN, field: friction_sigma}
  - {name: absurd-height-sigma, request: {terrain: {height_sigma: 1.0e300}},
     code: INVALID_TERRAIN, field: height_sigma}
  - {name: negative-friction-mean, request: {terrain: {friction_mean: -0.5}},
     code: INVALID_TERRAIN, field: friction_mean}
  - {name: tiny-negative-friction-mean, request: {terrain: {friction_mean: -1.0e-300}},
     code: INVALID_TERRAIN, field: friction_mean}
  - {name: absurd-friction-mean, request: {terrain: {friction_mean: 1.0e6}},
     code: INVALID_TERRAIN, field: friction_mean}
  - {name: absurd-height-mean, request: {terrain: {height_mean: 1.0e9}},
     code: INVALID_TERRAIN, field: height_mean}
  - {name: negative-worst-case-friction, request: {worst_case_frictions: [0.3, -0.2]},
     code: INVALID_TERRAIN, field: worst_case_frictions}
  - {name: oversized-worst-case-frictions,
     request: {method: worst-case, worst_case_frictions: {repeat: 0.5, count: 100001}},
     code: INVALID_TERRAIN, field: worst_case_frictions}

  # --- states
  - {name: initial-state-too-short, request: {initial_state: [0.0, 0.5]},
     code: INVALID_STATE, field: initial_state}
  - {name: initial-state-too-long, request: {initial_state: [0.0, 0.5, 0.0, 0.0, 0.0]},
     code: INVALID_STATE, field: initial_state}
  - {name: goal-state-one-value, request: {goal_state: [5.0]},
     code: INVALID_STATE, field: goal_state}
  - {name: initial-state-out-of-range, request: {initial_state: [1.0e9, 0.5, 0.0, 0.0]},
     code: INVALID_STATE, field: initial_state}
  - {name: oversized-initial-state, request: {initial_state: {repeat: 0.0, count: 1000000}},
     code: INVALID_STATE, field: initial_state}

  # --- horizon
  - {name: one-knot, request: {knots: 1}, code: INVALID_HORIZON, field: knots}
  - {name: a-million-knots, request: {knots: 1000000}, code: INVALID_HORIZON, field: knots}
  - {name: max-uint32-knots, request: {knots: 4294967295}, code: INVALID_HORIZON, field: knots}
  - {name: negative-duration, request: {duration: -1.0}, code: INVALID_HORIZON, field: duration}
  - {name: tiny-negative-duration, request: {duration: -1.0e-300},
     code: INVALID_HORIZON, field: duration}
  - {name: huge-duration, request: {duration: 1.0e9}, code: INVALID_HORIZON, field: duration}

  # --- weights and limits
  - {name: negative-erm-weight, request: {erm_weight: -1.0},
     code: INVALID_REQUEST, field: erm_weight}
  - {name: absurd-erm-weight, request: {erm_weight: 1.0e300},
     code: INVALID_REQUEST, field: erm_weight}
  - {name: negative-max-solve-time, request: {max_solve_time: -5.0},
     code: INVALID_REQUEST, field: max_solve_time}
  - {name: huge-max-solve-time, request: {max_solve_time: 1.0e9},
     code: INVALID_REQUEST, field: max_solve_time}

  # --- ids
  - {name: oversized-request-id, request_id: {repeat: "i", count: 100000},
     code: INVALID_REQUEST, field: request_id}
  - {name: empty-request-id, request_id: "", code: NONE}
  - {name: duplicate-request-id, inflight_duplicate: true,
     code: DUPLICATE_REQUEST, field: request_id}
  # the node's own job function injects no fault: the marker is just part of an id
  - {name: fault-marker-without-injection, request_id_suffix: "#fault=abort", code: NONE}

  # --- valid requests that must not come back as a plan, or as an error
  # the block has no vertical actuation: it cannot end 2 m above the ground at rest
  - {name: unreachable-goal, request: {knots: 21, goal_state: [5.0, 2.5, 0.0, 0.0]},
     code: INFEASIBLE}
  # actuator limits: bad limits are refused; a goal beyond them is INFEASIBLE
  - {name: control-limits-negative, request: {control_limits: [-1.0]},
     code: INVALID_REQUEST, field: control_limits}
  - {name: control-limits-wrong-count, request: {control_limits: [10.0, 10.0, 10.0]},
     code: INVALID_REQUEST, field: control_limits}
  - {name: oversized-control-limits, request: {control_limits: {repeat: -1.0, count: 1000000}},
     code: INVALID_REQUEST, field: control_limits}
  - {name: goal-beyond-control-limits,
     request: {knots: 21, goal_state: [10000.0, 0.5, 0.0, 0.0]}, code: INFEASIBLE,
     field: control_limits}
  - {name: zero-means-default,
     request: {duration: 0.0, erm_weight: 0.0, terrain: {friction_mean: 0.0, height_sigma: -0.0}},
     code: NONE}

# NaN and both infinities in every floating-point field of PlanRequest.
non_finite:
  labels: [nan, inf, minus-inf]
  values: [.nan, .inf, -.inf]
  fields:
    - {path: duration, code: INVALID_HORIZON}
    - {path: erm_weight, code: INVALID_REQUEST}
    - {path: max_solve_time, code: INVALID_REQUEST}
    - {path: terrain.height_mean, code: INVALID_TERRAIN}
    - {path: terrain.height_sigma, code: INVALID_TERRAIN}
    - {path: terrain.friction_mean, code: INVALID_TERRAIN}
    - {path: terrain.friction_sigma, code: INVALID_TERRAIN}
    - {path: initial_state, template: [0.0, X, 0.0, 0.0], code: INVALID_STATE}
    - {path: goal_state, template: [X, 0.5, 0.0, 0.0], code: INVALID_STATE}
    - {path: worst_case_frictions, template: [0.3, X], code: INVALID_TERRAIN}
    - {path: control_limits, template: [X], code: INVALID_REQUEST}
