# A request to plan a contact-implicit trajectory.
# Empty strings, empty arrays and zero numbers mean "use the scenario default
# from config/<model>.yaml" for that field.

# Stamp = time the request was made; frame_id = world frame of the states
# (empty = "world").
std_msgs/Header header

# Caller-chosen id echoed back in the result and in feedback (empty = the
# planner assigns one). Used to detect duplicate requests.
string request_id

# Which model to plan for: "block" (sliding block), "cart" (cart with a
# contact), "hopper" (planar hopper).
string model

# Planning method: "reference" (nominal terrain, strict complementarity),
# "erm" (expected residual minimization over the terrain distribution),
# "worst-case" (robust over the frictions in worst_case_frictions).
string method

# Optional override of how complementarity constraints are handled:
# "" (method default), "strict", "relaxed", "erm-friction", "erm-distance",
# "erm-combined".
string contact_handling

# Initial state [q; v] of the model: generalized positions (m or rad)
# followed by generalized velocities (m/s or rad/s). Length 2*nq, or empty
# for the scenario default.
float64[] initial_state

# Goal state [q; v], same layout and units as initial_state. Empty = default.
float64[] goal_state

# Trajectory duration, in seconds (s). 0 = default.
float64 duration

# Number of knot points of the transcription (>= 2). 0 = default.
uint32 knots

# Uncertain terrain model (ground height and friction, see
# TerrainUncertainty.msg). All zeros = default.
TerrainUncertainty terrain

# A terrain profile along x (height and friction mean and sigma per sample, see
# TerrainProfile.msg); when given it replaces `terrain` for the contacts. Empty x =
# the scenario's profile if it has one, else flat terrain as `terrain` describes.
TerrainProfile terrain_profile

# Weight of the ERM (expected residual) term in the cost (dimensionless,
# >= 0). 0 = default.
float64 erm_weight

# Friction coefficients (dimensionless) the worst-case method must be robust
# to. Empty = default.
float64[] worst_case_frictions

# Wall-clock limit on the solve, in seconds (s). 0 = default (no explicit
# limit beyond the configured one).
float64 max_solve_time

# How a simulator node replays the resulting plan: "" = its own `controller`
# parameter, "open-loop", "tvlqr" (under the plan's time-varying LQR) or "both"
# (open and closed loop side by side). The planner does not use it; it echoes it in
# PlannedTrajectory.request.
string replay_controller

# Actuator limits: |u_i| <= control_limits[i] for each control input (N, or N m for
# a joint torque; one value = the same limit for every input). Empty = the
# scenario's control_limits (config/<model>.yaml). A goal that cannot be reached
# within them is answered INFEASIBLE naming the bound.
float64[] control_limits

# Where the solve starts: "" or "library" (the nearest plan of the planner's plan
# library, mapped onto this request; the scenario's initial guess when it has none),
# "cold" (the initial guess: the answer of a planner without a library), "best" (both;
# the cheaper converged plan is answered, the other reported in PlannedTrajectory.start_*).
string start
