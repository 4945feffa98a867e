# A flight-controller command for the onboard fc node (service uav/<id>/fc/cmd), answered with
# FcCommandAck once the autopilot has done it or refused.
uint8 ARM = 0
uint8 DISARM = 1
# Take off through offboard to altitude_m above the current position and hold there.
uint8 TAKEOFF = 2
# AUTO.LAND where the vehicle is; acked once landed and disarmed.
uint8 LAND = 3
# Hold the current position (AUTO.LOITER, or an offboard hold where PX4 cannot hold).
uint8 HOLD = 4
# Switch to OFFBOARD, streaming the latest setpoint (or a hold point) first.
uint8 OFFBOARD = 5
std_msgs/Header header
uint8 command
# TAKEOFF only: height above the current position, m.
float64 altitude_m
