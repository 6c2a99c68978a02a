# The field a coil set is producing (computed from the measured currents through K).
std_msgs/Header header
geometry_msgs/Vector3 field_a_per_m   # H vector in A/m, rig frame (x right, y up, z out of the plane)
float64 magnitude_a_per_m             # |H| in A/m
float64 direction_rad                 # in-plane direction phi in rad, unwrapped near the last request
