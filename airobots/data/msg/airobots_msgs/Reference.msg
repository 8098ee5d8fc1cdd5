# REFERENCE (609) decoded: The ground station's position and yaw reference of one period (NED world) and its
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
float64 x_m
float64 y_m
float64 z_m
float64 yaw_rad
int64 phase
int64 timestamp
