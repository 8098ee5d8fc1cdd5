# SIMCTL (605) decoded: Simulator control: 1 pause, 2 resume, 3 reset, 4 step Arg periods, 5 RTF = Arg/1000.
# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay counts.
# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's 1e-4 s ticks.
std_msgs/Header header
int64 command
int64 arg
int64 timestamp
