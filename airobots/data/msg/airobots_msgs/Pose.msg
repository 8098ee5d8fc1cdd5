# POSE (601) decoded: Centre-of-mass position (NED world) and ZYX Euler attitude.
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
float64 x_m
float64 y_m
float64 z_m
float64 roll_rad
float64 pitch_rad
float64 yaw_rad
int64 timestamp
