# HAPTICDEV (608) decoded: Haptic device handle position from its rest centre (manipulator base axes) and buttons.
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
float64 px_m
float64 py_m
float64 pz_m
int64 buttons
int64 timestamp
