# Timing health of the simulator loop, published periodically by ballscrew_sim.
# In realtime mode a late or missing command is held (zero-order hold) and counted here.

string TIME_MODE_LOCKSTEP=lockstep
string TIME_MODE_REALTIME=realtime

std_msgs/Header header            # stamp: sim time of the report (s)
string time_mode                  # TIME_MODE_LOCKSTEP or TIME_MODE_REALTIME
uint64 samples                    # samples simulated since reset
uint64 late_commands              # commands that arrived after their sample was applied
uint64 missing_commands           # samples for which no command arrived (last one held)
uint64 watchdog_trips             # times the command watchdog forced the current to 0
float64 max_command_latency_s     # largest wall-clock delay state -> command (s)
float64 mean_command_latency_s    # mean wall-clock delay state -> command (s)
float64 real_time_factor          # sim time / wall time over the report period
