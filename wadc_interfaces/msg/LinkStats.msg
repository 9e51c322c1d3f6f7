# Statistics of one emulated communication link over a reporting window.

# stamp: end of the reporting window; frame_id: link name (e.g. "pmu3->pdc").
std_msgs/Header header
# Link name ("<source>-><destination>").
string link
# Counts since the start of the run.
uint64 sent
uint64 delivered
uint64 dropped
uint64 late
uint64 out_of_order
# Delivery latency over the reporting window (s).
float64 latency_mean
float64 latency_max
float64 latency_p95
# Sequence number of this statistics message.
uint32 seq
