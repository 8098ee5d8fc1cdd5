# MINPUTS (71) decoded: Delta manipulator torques: three base joints and about the end-effector axis.
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
float64 tau1_nm
float64 tau2_nm
float64 tau3_nm
float64 tau4_nm
int64 timestamp
