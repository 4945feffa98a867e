# The fc node's answer to an FcCommand.
std_msgs/Header header
# FcCommand command being answered.
uint8 command
bool accepted
# Why it failed (the step and PX4's reason), or empty.
string reason
