# The NCTF tuner (nctf_tuner): where experiments start and where results go. The
# experiments' own settings are service request fields (0 or empty: the tuner's default).
# Relative paths are relative to the node's working directory (graph.py: its run dir).
nctf_tuner:
  ros__parameters:
    results_dir: nctf_results   # every experiment's result saved here as YAML
    record: false               # start/stop the recorder around each experiment
    bag_dir: bags               # where those bags go
    travel_min_m: 0.0           # targets must stay within the travel (m) ...
    travel_max_m: 0.055         # ... 0-55 mm
    start_position_m: 0.005     # where experiments start from rest (m)
