# Supplementary exciter voltage-reference modulation sent by a wide-area controller.

# stamp: time tag of the measurements the command was computed from; frame_id: controller name.
std_msgs/Header header
# Generator names as in docs/conventions.md (e.g. "G3").
string[] generators
# Voltage-reference modulation per generator (pu), already clipped to the output limits.
float64[] values
# Command sequence number.
uint32 seq
# Name of the controller (or test signal) that produced the command.
string source
