# An image taken at an inspection viewpoint, for the report.
std_msgs/Header header
uint32 marker_id
string viewpoint
sensor_msgs/Image image
geometry_msgs/Pose world_from_body
float64[8] marker_corners_px
# All four marker corners (from the fused marker pose) fall inside the image.
bool marker_in_view
