# Progress of a long tuner experiment, published on tuner/progress and logged.
std_msgs/Header header        # stamp: wall time of the report
string experiment             # experiment name, e.g. "full_tuning", "ultimate_gain"
string message                # what it is doing now, human-readable
float64 fraction              # 0..1 done
