std_msgs/Header header
uint64 sequence
uint8 command
bool accepted
# Why it was refused, or what it changed.
string reason
# MissionStatus PHASE_* after the command.
uint8 phase
