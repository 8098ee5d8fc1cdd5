# HAPTIC (607) decoded: Force to render on the operator's hand, manipulator base axes; Contact 1 while touching.
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
float64 fx_n
float64 fy_n
float64 fz_n
int64 contact
int64 timestamp
