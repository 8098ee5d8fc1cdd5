# One datagram exactly as it crossed the wire (the log's airobots.RawDatagram).
# header.stamp: the bag's time of the message (the receive time, or the simulator's
# clock with `export --time sim`).
std_msgs/Header header
uint8[] data
# ns on the recorder's clock (the log's time)
uint64 receive_time_ns
string src_host
uint32 src_port
string dst_host
uint32 dst_port
bool valid
# '' when valid; else short, length_mismatch, unknown_type, bad_size, bad_crc, out_of_range
string reject_reason
# 'in' (to the vehicle) or 'out' (from it)
string direction
# PacketType name or UNKNOWN
string packet_type
