# Time-aligned set of PMU frames emitted by a phasor data concentrator.

# stamp: the common measurement time tag of the set; frame_id: PDC name.
std_msgs/Header header
# Sequence number of this PDC output stream.
uint32 seq
# Frames that arrived within the wait window, sorted by pmu_id.
PhasorFrame[] frames
# Number of PMUs the PDC expects in each set.
uint16 expected_count
# PMUs whose frame for this time tag had not arrived when the set was emitted.
uint16 missing_count
uint16[] missing_pmu_ids
# Frames received since the previous set whose time tag had already been emitted.
uint16 late_count
# Time (s) the PDC waited past the time tag before emitting the set.
float64 wait_time
