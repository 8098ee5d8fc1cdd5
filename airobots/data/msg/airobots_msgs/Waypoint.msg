# One released waypoint of WAYPOINTS: NED position (m), yaw (rad), hold (s).
int64 id
float64 x_m
float64 y_m
float64 z_m
float64 yaw_rad
float64 hold_s
