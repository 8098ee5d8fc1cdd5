# WAYPOINTS (604) decoded: The waypoint list, sent every 2 s and on change.
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
airobots_msgs/Waypoint[] waypoints
int64 timestamp
