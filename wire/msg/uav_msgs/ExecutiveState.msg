# The executive's working memory: the task tree, the running node and the emphasis values.
std_msgs/Header header
TaskNode[] nodes
# Id of the running concrete node; -1 if none.
int32 active_node
