# Loop-time statistics of one node over the last reporting window.
string name
float32 mean_ms
float32 max_ms
uint64 count
