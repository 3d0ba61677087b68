# Time-varying state feedback of a plan (published with it on ~/feedback_gains):
# during knot interval k, i.e. for time_from_start[k] <= t < time_from_start[k+1],
#   u = u_ff[k] - K[k] (x - x_ref(t)),  then clipped to [u_lower, u_upper],
# where u is the effort on each actuated joint, in control_names order (the joints of
# ~/<robot>/joint_trajectory, in its order: one row of K per joint), u_ff the plan's
# effort B u on those joints, x = [q; v] the WHOLE state in state_names order (every
# coordinate of the robot, unactuated ones included, then their rates "<name>_dot": the
# feedback needs the estimate of all of them) and x_ref(t) the plan's state
# interpolated linearly between knots. K[k] is the time-varying LQR of the dynamics
# linearized along the plan with its planned contact modes, mapped through B
# (erm_planner/simulation/tracking.py, erm_planner/ros/conversions.py).

# Stamp = the plan's stamp; frame_id = world frame.
std_msgs/Header header

# Id of the plan request these gains belong to.
string request_id

# Names of the state entries (the coordinates, then their rates "<name>_dot") and of
# the rows (the actuated joints of ~/<robot>/joint_trajectory).
string[] state_names
string[] control_names

# Dimensions: num_intervals gains of control_dim x state_dim.
uint32 num_intervals
uint32 state_dim
uint32 control_dim

# Start time of each interval from the plan's start (s), num_intervals + 1 values
# (the last one is the end of the horizon).
float64[] time_from_start

# The gains, row-major per interval: K[k][i][j] = gains[(k * control_dim + i) * state_dim + j].
float64[] gains

# Planned contact mode per interval and contact (0 none, 1 stick, 2 slide),
# modes[k * num_contacts + c].
uint32 num_contacts
uint8[] modes

# Saturation of each joint's effort (control_dim values each): the range of B u over
# the controls' bounds.
float64[] u_lower
float64[] u_upper
