# An operator command to one drone. Answered by MissionCommandAck.
uint8 START = 0
uint8 STOP = 1
uint8 ABORT = 2
uint8 HOLD = 3
uint8 RESUME = 4
uint8 LAND = 5
std_msgs/Header header
uint8 command
# For START: the mission file's text (TOML); empty means the drone's configured mission.
string mission
# Who sent it (ground station id).
string issuer
uint64 sequence
