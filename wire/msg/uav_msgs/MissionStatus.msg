# Mission phase and progress of one drone.
uint8 PHASE_IDLE = 0
uint8 PHASE_TAKING_OFF = 1
uint8 PHASE_EXPLORING = 2
uint8 PHASE_INSPECTING = 3
uint8 PHASE_HOLDING = 4
uint8 PHASE_LANDING = 5
uint8 PHASE_LANDED = 6
uint8 PHASE_COMPLETED = 7
uint8 PHASE_FAILED = 8
uint8 PHASE_ABORTED = 9
std_msgs/Header header
uint8 phase
string mission_name
uint32 exploration_points_reached
uint32 exploration_points_total
uint32 spots_found
uint32 spots_inspected
uint32 spots_skipped
float64 distance_m
# Mission time: from the accepted start to now, or to the mission's end once it ended (then it stays).
float64 elapsed_s
# When the start was accepted, on the header's clock; zero before a start.
builtin_interfaces/Time started
string last_error
bool ground_link_ok
uint32 plans_onboard
uint32 plans_ground
# Plans meant for the ground that were computed onboard (late, gone, no path, refused).
uint32 plan_fallbacks
# The ground planner's last measured round trip (reply time less its compute time); NaN before one.
float64 ground_rtt_ms
# Unseen space within the stopping distance ahead: times the drone stopped short of it, of those
# times it turned its camera there first, and times it flew on into space that stayed unseen.
uint32 unseen_stops
uint32 unseen_looks
uint32 unseen_blind
# The printed marker sides the running mission states: of every marker not listed (0 if it states
# none), and by id. Perception places a stated marker by its stated side, and measures the others.
float64 stated_marker_side_m
uint32[] stated_marker_ids
float64[] stated_marker_sides_m
