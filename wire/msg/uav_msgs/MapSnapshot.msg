# The whole known map at one version; deltas with from_version >= version follow it.
std_msgs/Header header
uint64 version
float64 resolution_m
# Integer voxel keys as (x, y, z) triples of every known voxel.
int32[] keys
# Classification of each key (MapDelta STATE_*).
uint8[] states
