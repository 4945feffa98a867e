# A place the drone flies to for inspection, in the world frame.
uint8 STATUS_IDEAL = 0
uint8 STATUS_ADJUSTED = 1
uint8 STATUS_INFEASIBLE = 2
# approach, TL, TR, BR or BL.
string name
geometry_msgs/Point position
float64 yaw_rad
uint8 status
string reason
