# Marks the start and the end of an experiment in a recording, so that analysis can find
# each one in a bag. Published by the tuner on the phase boundaries.

string PHASE_START=start
string PHASE_STOP=stop

std_msgs/Header header        # stamp: sim time of the boundary (s)
string experiment             # experiment name, e.g. "open_loop", "ultimate_gain", "step"
string run_id                 # unique id shared by the start and stop markers of one run
string phase                  # PHASE_START or PHASE_STOP
string parameters_yaml        # the experiment's parameters, as a YAML mapping (SI units)
string result_yaml            # on PHASE_STOP: its results as a YAML mapping ("" on start)
bool success                  # on PHASE_STOP: whether the experiment succeeded
