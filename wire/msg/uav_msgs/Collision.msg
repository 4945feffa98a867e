# Simulator ground truth: the vehicle touched something.
std_msgs/Header header
uint32 vehicle
string obstacle
geometry_msgs/Point position
float64 penetration_m
uint64 count
