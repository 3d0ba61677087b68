# Time-varying state feedback of a plan (published with it on ~/feedback_gains):
# during knot interval k, i.e. for time_from_start[k] <= t < time_from_start[k+1],
#   u = u_ff[k] - K[k] (x - x_ref(t)),  then clipped to [u_lower, u_upper],
# where x = [q; v] over state_names, u over control_names, x_ref(t) the plan's state
# interpolated linearly between knots and u_ff the plan's control (the effort of
# ~/joint_trajectory). K[k] is the time-varying LQR of the dynamics linearized along
# the plan with its planned contact modes (erm_planner/simulation/tracking.py).

# Stamp = the plan's stamp; frame_id = world frame.
std_msgs/Header header

# Id of the plan request these gains belong to.
string request_id

# Names of the state entries (the coordinates, then their rates "<name>_dot") and of
# the controls (the actuated joints of ~/joint_trajectory).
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

# Saturation of the controller (control_dim values each).
float64[] u_lower
float64[] u_upper
