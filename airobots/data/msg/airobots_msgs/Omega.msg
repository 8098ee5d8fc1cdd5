# OMEGA (45) decoded: Gyro body rate (FRD) as counts: rate = (v - 512) * omega_fs / 512.
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
int64 vx
int64 vy
int64 vz
int64 timestamp
