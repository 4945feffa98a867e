# Voxels whose classification changed between two map versions.
uint8 STATE_UNKNOWN = 0
uint8 STATE_FREE = 1
uint8 STATE_OCCUPIED = 2
std_msgs/Header header
uint64 from_version
uint64 to_version
float64 resolution_m
# Integer voxel keys as (x, y, z) triples: the voxel's centre is (key + 0.5) * resolution_m.
int32[] keys
# New classification of each key (STATE_*).
uint8[] states
