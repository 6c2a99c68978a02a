# A phase marker of a scripted experiment.
std_msgs/Header header
uint8 KIND_START=0
uint8 KIND_PHASE=1
uint8 KIND_END=2
uint8 KIND_ABORT=3
uint8 kind
string experiment                # experiment name
string phase                     # name of the step or phase that starts now
uint32 step_index
uint32 repeat_index
float64 target_magnitude_a_per_m
float64 target_direction_rad
string detail
