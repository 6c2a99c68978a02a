# A requested uniform field in the robot plane (model.md convention):
# H = magnitude * (-sin(direction), cos(direction), 0), direction measured from +y, CCW positive.
std_msgs/Header header
float64 magnitude_a_per_m   # requested |H| in A/m, must be finite and >= 0
float64 direction_rad       # requested field direction phi in rad (unwrapped; any finite value)
