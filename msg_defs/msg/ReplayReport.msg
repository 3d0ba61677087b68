# Outcome of replaying a planned trajectory's controls open-loop in the
# time-stepping (LCP) simulator on one sampled terrain.

# Stamp = time the replay finished.
std_msgs/Header header

# Id of the plan request whose trajectory was replayed.
string request_id

# Planning method of that trajectory ("reference", "erm", "worst-case").
string method

# Index of this replay among the sampled terrains (0-based).
uint32 replay_index

# Coulomb friction coefficient used in this replay (dimensionless).
float64 friction

# Ground height offset used in this replay, in metres (m).
float64 height_offset

# State [q; v] at the end of the replay (m or rad, then m/s or rad/s).
float64[] final_state

# Signed final position error as in the paper: final x minus goal x (m).
float64 final_position_error

# Number of simulation steps whose LCP solve failed.
uint32 lcp_failures

# Simulation times of those failures, in seconds (s).
float64[] lcp_failure_times

# Path of the MCAP file the replay was recorded to (empty = not recorded).
string mcap_path

# Controller of this replay: "open-loop" (the plan's controls held between knots) or
# "tvlqr" (the plan's time-varying LQR around it, saturated; erm_planner/simulation/tracking.py).
string controller

# State tracking error |x - x_plan(t)| (Euclidean norm over q in m / rad and v in
# m/s / rad/s) over the replay's time points: its RMS and its maximum.
float64 tracking_rms
float64 tracking_max

# Control effort: sum over steps of dt * |u|^2 (N^2 m^2 s or N^2 s, by robot).
float64 control_effort

# Fraction (0-1) of steps whose simulated contact mode (none / stick / slide per
# contact) differs from the planned one.
float64 mode_mismatch

# How the replay ended (erm_planner/simulation/outcomes.py): "reached" (every point of
# the robot within goal_tolerance of its place at the goal), "missed" (upright, within
# the joint limits, farther than that), "fell" (a link other than a foot in the ground,
# or the base sunk), "joint_limit" (a joint beyond its limit), "diverged" or
# "lcp_failed" (the simulator stopped the replay). Empty in a refusal (error_msg).
string outcome

# The goal tolerance the outcome was judged with, and the largest distance of a point
# of the robot (contacts, link origins and ends) at the end from its place at the goal,
# in metres (m).
float64 goal_tolerance
float64 goal_distance

# Lowest distance of a link origin or end (not a contact) to the terrain over the
# replay, in metres (m; negative: inside the ground).
float64 min_body_clearance

# Largest excess of a joint beyond its limit over the replay (rad, or m for a
# prismatic joint; 0 = within the limits).
float64 joint_limit_violation

# Why the plan was not replayed (empty = it was): a plan that fails the simulator's
# checks (time not finite or not increasing, array sizes, horizon or knots beyond the
# planner's limits) is answered with one report holding only this, request_id and method.
string error_msg
