# All markers detected in one image; the header carries the image's stamp and camera frame.
std_msgs/Header header
MarkerDetection[] detections
