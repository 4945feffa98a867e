# Ask a planner for an obstacle-free path and trajectory.
std_msgs/Header header
uint64 request_id
string requester
geometry_msgs/Point start
geometry_msgs/Vector3 start_velocity
geometry_msgs/Point goal
float64 goal_tolerance_m
# Map version the requester holds; the planner says which it used.
uint64 map_version
# Absolute time by which the reply is useless.
builtin_interfaces/Time deadline
uint32 budget_ms
float64 radius_m
float64 cruise_speed_m_s
uint64 seed
# The requester's flight volume (its geofence: a drone's own area when several share a world); the
# planner keeps within both it and its own bounds. All zero: none given.
geometry_msgs/Point bounds_min
geometry_msgs/Point bounds_max
