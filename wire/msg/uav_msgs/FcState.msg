# Flight-controller state as the onboard fc node sees it (from PX4's HEARTBEAT, EXTENDED_SYS_STATE,
# SYS_STATUS and BATTERY_STATUS).
uint8 MODE_UNKNOWN = 0
uint8 MODE_MANUAL = 1
uint8 MODE_ALTCTL = 2
uint8 MODE_POSCTL = 3
uint8 MODE_HOLD = 4
uint8 MODE_TAKEOFF = 5
uint8 MODE_LAND = 6
uint8 MODE_RTL = 7
uint8 MODE_MISSION = 8
uint8 MODE_OFFBOARD = 9
uint8 MODE_STABILIZED = 10
uint8 MODE_DESCEND = 11
uint8 MODE_TERMINATION = 12
uint8 MODE_ACRO = 13
uint8 LANDED_UNDEFINED = 0
uint8 LANDED_ON_GROUND = 1
uint8 LANDED_IN_AIR = 2
uint8 LANDED_TAKEOFF = 3
uint8 LANDED_LANDING = 4
std_msgs/Header header
bool connected
bool armed
uint8 mode
uint32 custom_mode
uint8 landed_state
float32 battery_voltage_v
# Remaining charge 0..1; NaN when unknown.
float32 battery_remaining
bool offboard_signal_ok
bool failsafe
uint8 estimator_reset_counter
# Round trip of the last TIMESYNC with the autopilot, ms; NaN until measured.
float32 link_rtt_ms
# Last STATUSTEXT or the reason of the last refusal.
string status_text
