# Status of a wide-area damping controller node.

uint8 STATE_IDLE=0
uint8 STATE_RUNNING=1
uint8 STATE_HOLD=2
uint8 STATE_FALLBACK=3
uint8 STATE_DISABLED=4

# stamp: time of the status; frame_id: controller name.
std_msgs/Header header
# Controller name (from the controller file).
string controller
# Controller state (see STATE_* constants). HOLD: inputs missing, output held.
uint8 state
# Sequence number of this status message.
uint32 seq
# Sequence number of the last input set used.
uint32 input_seq
# Age (s) of the oldest input used in the last update.
float64 input_age
# Input signals missing in the last update.
string[] missing_inputs
# Number of updates whose output was clipped to its limits.
uint32 saturated_count
# Wall-clock time (s) of the last controller update.
float64 compute_time
# Free-text detail.
string message
