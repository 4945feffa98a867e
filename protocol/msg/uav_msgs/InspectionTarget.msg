# An inspection spot turned into viewpoints (the paper's eqs. 2-4).
std_msgs/Header header
uint32 marker_id
geometry_msgs/Pose world_from_marker
uint32 sightings
float64 standoff_m
float64 square_side_m
Viewpoint approach
# Top-left, top-right, bottom-right, bottom-left.
Viewpoint[4] square
bool feasible
string reason
