# The planned contact forces of a plan, beside its ~/joint_trajectory (published on
# ~/contact_forces): one point per knot interval k, held over
# time_from_start[k] <= t < time_from_start[k+1] as the controls are.

# Stamp = the plan's stamp; frame_id = world frame (forces in it: +z normal, +x tangent).
std_msgs/Header header

string request_id

# Contact point names (the robot's), num_contacts of them.
string[] contact_names

# Start of each interval from the plan's start (s).
float64[] time_from_start

# Forces in N (impulse plans are divided by the knot step), row-major
# [k * num_contacts + c]: the normal force and the net friction force (+t minus -t).
float64[] normal_force
float64[] friction_force

# Planned contact mode per interval and contact (0 none, 1 stick, 2 slide).
uint8[] modes
