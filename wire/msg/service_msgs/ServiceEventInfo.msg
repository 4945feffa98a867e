# What every service event carries (ROS 2's service_msgs/msg/ServiceEventInfo). Here only for the
# type hashes of services: rosidl describes a service with its synthesized _Event message.
uint8 REQUEST_SENT = 0
uint8 REQUEST_RECEIVED = 1
uint8 RESPONSE_SENT = 2
uint8 RESPONSE_RECEIVED = 3

uint8 event_type
builtin_interfaces/Time stamp
char[16] client_gid
int64 sequence_number
