# WRENCH (565) decoded: Resultant force and torque on the vehicle, body FRD (upward thrust is negative fz).
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
float64 fx_n
float64 fy_n
float64 fz_n
float64 tau_x_nm
float64 tau_y_nm
float64 tau_z_nm
int64 buttons
int64 timestamp
