# EEFORCE (602) decoded: Manipulator command in task space, manipulator base frame (axes parallel to FRD).
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
float64 fx_n
float64 fy_n
float64 fz_n
float64 tau_z_nm
int64 timestamp
