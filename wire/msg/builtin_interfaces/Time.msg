# Time since the clock's epoch (UNIX epoch for real time, simulation start for simulated time).
int32 sec
uint32 nanosec
