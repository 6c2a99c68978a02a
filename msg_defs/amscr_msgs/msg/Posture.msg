# An equilibrium posture of the robot (true, predicted or simulated).
std_msgs/Header header
float64[] segment_angles_rad     # absolute angle theta_i of each segment (i = 1..n), rad, from +y CCW
float64 tip_angle_rad            # tangent angle at the free end, rad, same convention
float64[] shape_x_m              # centreline points from the clamp (0, 0) to the tip, m
float64[] shape_y_m
int32 branch                     # index of the equilibrium branch (increments at every snap)
bool stable                      # the Hessian is positive definite
float64 stability_margin         # smallest Hessian eigenvalue (dimensionless, > 0 when stable)
float64 field_magnitude_a_per_m  # the field this posture belongs to
float64 field_direction_rad
bool snapped                     # this posture follows a snap (the branch before it ended)
