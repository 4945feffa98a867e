uint8 STATUS_EXACT = 0
uint8 STATUS_APPROXIMATE = 1
uint8 STATUS_TIMEOUT = 2
uint8 STATUS_INVALID_START = 3
uint8 STATUS_INVALID_GOAL = 4
uint8 STATUS_NO_SOLUTION = 5
uint8 STATUS_REJECTED = 6
std_msgs/Header header
uint64 request_id
uint8 status
geometry_msgs/Point[] path
TrajectorySegment[] trajectory
float64 cost_m
uint64 map_version
# Where it was computed: onboard or ground/<gid>.
string planner_host
float64 compute_time_ms
uint64 iterations
