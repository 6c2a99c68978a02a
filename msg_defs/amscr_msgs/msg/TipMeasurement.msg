# Tip of the robot measured from one camera frame.
std_msgs/Header header           # stamp and frame of the image it was measured in
bool valid                       # false when the frame could not be used; see reason
string reason                    # empty when valid; otherwise why (e.g. "no robot found")
float64 tip_angle_rad            # tangent angle at the free end, rad, from +y CCW (model.md)
float64 tip_x_mm                 # tip position relative to the clamp, mm (x right, y up)
float64 tip_y_mm
float64 confidence               # 0..1
