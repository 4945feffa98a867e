# Resource use of one process, at 1 Hz.
std_msgs/Header header
string process
# Percent of one core (can exceed 100 on several cores).
float32 cpu_process_pct
# Percent of all cores.
float32 cpu_system_pct
uint64 memory_rss_bytes
uint64 memory_system_used_bytes
uint64 memory_system_total_bytes
NodeLoop[] loops
# Round trip to the flight controller (TIMESYNC); NaN when unknown.
float32 link_rtt_ms
uint64 dropped_frames
# Colour images the detection node searched, left (over its rate or while busy), and the markers
# it found in them.
uint64 detection_frames
uint64 detection_skipped_frames
uint64 markers_detected
# Samples and requests this process's nodes received that did not decode: logged, skipped or
# refused, and counted here (anyone on the network may send them).
uint64 malformed_inputs
