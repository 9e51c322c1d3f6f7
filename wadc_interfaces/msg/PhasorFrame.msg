# One synchrophasor data frame of one PMU (modelled on IEEE C37.118.2 data frames).
# Per unit quantities are on the system base (100 MVA for ieee39).

# STAT word bits (C37.118.2-2011, Table 7). Bit 15 is the most significant bit.
uint16 STAT_DATA_ERROR_MASK=49152
uint16 STAT_DATA_ERROR_PMU_ERROR=16384
uint16 STAT_DATA_ERROR_TEST_MODE=32768
uint16 STAT_DATA_ERROR_DO_NOT_USE=49152
uint16 STAT_PMU_SYNC_ERROR=8192
uint16 STAT_DATA_SORTING_BY_ARRIVAL=4096
uint16 STAT_PMU_TRIGGER=2048
uint16 STAT_CONFIG_CHANGE=1024
uint16 STAT_DATA_MODIFIED=512
uint16 STAT_TIME_QUALITY_MASK=448
uint16 STAT_TIME_QUALITY_SHIFT=6
uint16 STAT_UNLOCKED_TIME_MASK=48
uint16 STAT_UNLOCKED_TIME_SHIFT=4
uint16 STAT_TRIGGER_REASON_MASK=15

# Quality flags set by the emulator (bit mask; 0 means good).
uint8 QUALITY_GOOD=0
uint8 QUALITY_STALE=1
uint8 QUALITY_SUBSTITUTED=2
uint8 QUALITY_NOISY=4
uint8 QUALITY_INVALID=128

# stamp: measurement time tag (SOC + FRACSEC); frame_id: PMU station name.
std_msgs/Header header
# C37.118 IDCODE of the data stream.
uint16 pmu_id
# Bus number (case numbering) where the voltage is measured.
uint32 bus
# Positive-sequence voltage phasor: magnitude (pu) and angle (rad).
float64 voltage_magnitude
float64 voltage_angle
# Frequency (Hz) and rate of change of frequency (Hz/s).
float64 frequency
float64 rocof
# Monitored lines, named as in docs/conventions.md without the signal prefix (e.g. "16_17").
string[] line_names
# Current phasors of the monitored lines at this bus: magnitude (pu) and angle (rad).
float64[] current_magnitude
float64[] current_angle
# Optional line active and reactive power (pu); empty or one value per line.
float64[] active_power
float64[] reactive_power
# Frame sequence number of this PMU stream.
uint32 seq
# C37.118 STAT word (see STAT_* constants).
uint16 stat
# Emulator quality flags (see QUALITY_* constants).
uint8 quality
