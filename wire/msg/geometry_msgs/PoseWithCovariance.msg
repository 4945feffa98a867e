Pose pose
# Row-major 6x6 covariance of (x, y, z, rot x, rot y, rot z).
float64[36] covariance
