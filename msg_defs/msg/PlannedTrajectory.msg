# Result of a planning request: either a trajectory (error_code == NONE) or
# an error (error_code != NONE, error_msg says why). Error codes follow the
# nav2 convention: 0 is success, small values are request errors, 10+ are
# solver/run-time errors.

uint16 NONE=0
uint16 UNKNOWN=1
uint16 INVALID_REQUEST=2
uint16 UNKNOWN_MODEL=3
uint16 UNKNOWN_METHOD=4
uint16 INVALID_TERRAIN=5
uint16 INVALID_STATE=6
uint16 INVALID_HORIZON=7
uint16 SOLVER_FAILED=10
uint16 INFEASIBLE=11
uint16 MAX_ITERATIONS=12
uint16 TIMEOUT=13
uint16 NUMERICAL_ERROR=14
uint16 CANCELED=15
uint16 BUSY=16
uint16 DUPLICATE_REQUEST=17

# Values of force_units: what the contact arrays (lambda_normal, lambda_tangent) hold.
string FORCE_UNITS_FORCE="force"
string FORCE_UNITS_IMPULSE="impulse"

# Stamp = time the result was produced; frame_id = world frame of q.
std_msgs/Header header

# Id of the request this answers (copied from the request, or assigned).
string request_id

# One of the constants above; NONE (0) on success.
uint16 error_code

# Human-readable explanation when error_code != NONE (empty on success).
string error_msg

# The request as it was actually solved: every defaulted field filled in
# from the scenario config.
PlanRequest request

# The resolved request as the planner solved it, as versioned JSON
# ({"version": 1, "request": erm_planner.request.ResolvedRequest.to_dict()}): every value,
# also those the PlanRequest fields above do not carry (the scenario's state, control and
# tracking weights, velocity limits, dynamics form) and the solve plan (its stages and
# their IPOPT options). A replay rebuilds the plan's request from it, not from its own
# config/, so its TVLQR gains are the planner's. Empty in an answer without a plan;
# a message without it (recorded before the field existed) is resolved again from the
# echoed request against the reader's scenario config.
string resolved_request_json

# Solver's own return status text (e.g. IPOPT "Solve_Succeeded").
string solver_status

# Number of solver iterations (summed over relaxation stages).
uint32 iterations

# Wall-clock solve time, in seconds (s).
float64 solve_time

# Final objective value (dimensionless, problem-dependent scale).
float64 cost

# Largest complementarity violation over all knots and contacts, in the
# units of the products (gap [m] x force [N], or velocity [m/s] x force [N]).
float64 max_complementarity_violation

# Largest absolute residual of the discretized dynamics constraints
# (m for positions, m/s for velocities).
float64 max_dynamics_residual

# Names of the nq generalized coordinates (e.g. "x", "z", "theta").
string[] coordinate_names

# Names of the nu actuated inputs.
string[] control_names

# Names of the nc contact points.
string[] contact_names

# Time of each knot, in seconds (s) from the start; length num_knots.
float64[] time

# Dimensions of the arrays below.
uint32 num_knots
uint32 nq
uint32 nu
uint32 nc

# Generalized positions (m or rad), row-major num_knots x nq: row k is the
# configuration at time[k].
float64[] q

# Generalized velocities (m/s or rad/s), row-major num_knots x nq.
float64[] v

# The arrays below have ONE ROW PER INTERVAL, (num_knots - 1) rows: row k acts
# between knot k and knot k+1 (zero-order hold) and pairs with the state at
# knot k+1 in the backward-Euler dynamics.
# Forces are in N; when force_units is FORCE_UNITS_IMPULSE (the hopper) the
# contact values are impulses per interval in N*s (see force_units below).

# Control inputs (N or N*m), row-major (num_knots - 1) x nu.
float64[] u

# Normal contact forces (N), row-major (num_knots - 1) x nc.
float64[] lambda_normal

# Tangential (friction) contact forces (N), row-major (num_knots - 1) x 2*nc;
# for each contact the +t component then the -t component (both >= 0).
float64[] lambda_tangent

# Sliding-velocity slack of each contact (m/s), row-major (num_knots - 1) x nc.
float64[] gamma

# Units of lambda_normal and lambda_tangent: FORCE_UNITS_FORCE ("force": N) or
# FORCE_UNITS_IMPULSE ("impulse": N*s per interval). Set from the plan (the
# scenario's force_units); empty only in an error answer without arrays.
string force_units

# Contact physics of the plan at the planner's terrain (erm_planner.diagnostics; NaN in
# an error answer without arrays): the largest penetration (min phi, m); the fraction of
# the normal impulse applied while the contact is more than 1 cm above the ground; the
# largest phi (m) at which lambda_normal exceeds 1 % of the robot's weight (NaN: never);
# the largest friction-cone excess lambda_T+ + lambda_T- - mu lambda_N at the mean friction
# (force_units; > 0 means outside the cone).
float64 min_phi
float64 distance_impulse_fraction
float64 max_phi_under_load
float64 friction_cone_excess

# Where the solve started: start_source "cold" (the scenario's initial guess), "library"
# (the plan library's entry start_entry, at request distance start_distance: the
# normalized distance between the two requests, erm_planner.library.request_distance;
# NaN for a cold start) or "plan" (a given plan: a receding-horizon re-solve).
# start_note: why a library start was not taken or did not hold, and with start "best"
# the other start's outcome.
string start_source
string start_entry
float64 start_distance
string start_note
