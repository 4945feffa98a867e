# One node of the executive's working memory.
uint8 STATE_WAITING = 0
uint8 STATE_ENABLED = 1
uint8 STATE_RUNNING = 2
uint8 STATE_POSTPONED = 3
uint8 STATE_ACCOMPLISHED = 4
uint8 STATE_FAILED = 5
uint32 id
# Parent node id; -1 for the root.
int32 parent
string name
bool concrete
uint8 state
float64 emphasis
# Bound behaviour for concrete nodes.
string behaviour
# Why the node is waiting or postponed.
string reason
