# One detected fiducial marker (an inspection spot).
uint32 marker_id
string dictionary
float64 side_m
# Image corners in pixels, OpenCV's order: top-left, top-right, bottom-right, bottom-left (x, y pairs).
float64[8] corners_px
geometry_msgs/Pose camera_from_marker
# World pose through the body pose at the image stamp; NaN position when that pose is unknown.
geometry_msgs/Pose world_from_marker
float64 reprojection_error_px
# Row-major 6x6 covariance of camera_from_marker (x, y, z, rot x, rot y, rot z).
float64[36] covariance
