# MSTATE (603) decoded: End-effector position and yaw relative to the manipulator base, and its measured force.
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
float64 px_m
float64 py_m
float64 pz_m
float64 yaw_rad
float64 fx_n
float64 fy_n
float64 fz_n
int64 timestamp
