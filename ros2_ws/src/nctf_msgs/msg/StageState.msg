# One sample of the stage as a real drive and its sensors would report it.
# Published by ballscrew_sim once per controller sample (T = 0.2 ms, 5 kHz).
# SI units: m, A. In lockstep the controller answers with a CurrentCommand carrying the
# same sample_index.

std_msgs/Header header        # stamp: sim time of sample k (s); frame_id: "" (unused)
uint64 sample_index           # k: samples since the simulator started; never resets
uint32 reset_count            # stage resets since the simulator started (stage/reset,
                              # stage/set_friction: the table put at rest, the index
                              # skipping one); a change tells a reset from missed samples

float64 position_m            # laser interferometer reading of the table (m): true position
                              # plus sensor noise, quantised to the laser resolution
                              # (1.24 nm on the paper's stage)
int64 encoder_count           # motor encoder count since reset (counts); the counts per
                              # revolution are a simulator parameter
float64 current_a             # motor current actually applied over the sample that ends
                              # at this stamp (A), after the amplifier limits
bool amplifier_saturated      # true when the amplifier was at a limit in that sample: the
                              # current at 6 A, or the command cut by the 6 A or 45 V limit
bool travel_limit_active      # true when the table is at a travel limit (55 mm range)
string fault                  # latched stage fault: "" (none), "end_stop_low",
                              # "end_stop_high", "numerical"; cleared only by a reset
