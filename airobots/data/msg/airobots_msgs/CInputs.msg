# CINPUTS (3) decoded: Servo board input: Servo1..8 vanes (2048 neutral), Servo9 fan (0..4096).
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
int64 servo1
int64 servo2
int64 servo3
int64 servo4
int64 servo5
int64 servo6
int64 servo7
int64 servo8
int64 servo9
int64 timestamp
