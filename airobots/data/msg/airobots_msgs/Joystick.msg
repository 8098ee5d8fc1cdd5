# JOYSTICK (1) decoded: Joypad axes (0..1024, 512 centre) and buttons. A yaw rate, B climb, C lateral, D forward.
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
int64 axis_a
int64 axis_b
int64 axis_c
int64 axis_d
int64 buttons
int64 timestamp
