# IMAGE (606) decoded: One datagram of a raw camera frame.
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
int64 camera
int64 frame_seq
int64 width
int64 height
int64 encoding
int64 frag_index
int64 frag_count
int64 offset
int64 timestamp
