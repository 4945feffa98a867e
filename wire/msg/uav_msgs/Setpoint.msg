# Trajectory setpoint in the world frame (ENU), shaped like px4_msgs/TrajectorySetpoint:
# a NaN component is not controlled.
std_msgs/Header header
geometry_msgs/Point position
geometry_msgs/Vector3 velocity
geometry_msgs/Vector3 acceleration
float64 yaw_rad
float64 yaw_rate_rad_s
