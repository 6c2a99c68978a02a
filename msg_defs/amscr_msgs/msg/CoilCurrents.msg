# Currents of the three coil pairs (x, y, z), in A.
std_msgs/Header header
uint8 STATE_DISABLED=0
uint8 STATE_ENABLED=1
uint8 STATE_ESTOP=2
uint8 state                  # one of the STATE_* constants
float64[3] requested_a       # K^-1 H of the last accepted request after the whole-vector limit (divide by saturation_scale for the unlimited value), A
float64[3] commanded_a       # what the driver commands to the backend (limited, ramped), A
float64[3] measured_a        # what the backend reports, A
bool saturated               # the request needed more than the limit and was scaled down as a whole
float64 saturation_scale     # factor applied to the request (1.0 when not saturated)
bool watchdog_tripped        # no request within the command timeout: ramping to 0 A
string fault                 # empty, or why the driver refuses to drive (e.g. over-temperature)
