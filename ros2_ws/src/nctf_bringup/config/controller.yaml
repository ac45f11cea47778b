# The NCTF controller (nctf_controller), parameters by their ROS names, SI units
# (1 A s/mm = 1000 A s/m). These are the node's defaults: no gains until the tuner (or
# you) sets them; the NCT is loaded by service (controller/load_nct), not from here.
# Gains can be changed live: ros2 param set /nctf_controller kp_a_s_per_m 960.0
nctf_controller:
  ros__parameters:
    kp_a_s_per_m: 0.0           # NCTF proportional gain KP (A s/m)
    ki_a_per_m: 0.0             # NCTF integral gain KI (A/m)
    antiwindup: true            # conditionally-freeze antiwindup, Eq. 6
    u_max_a: 6.0                # amplifier limit us of Eq. 6 (A)
    state_every: 1              # publish controller/state every N samples
    time_mode: lockstep         # the simulator's (the launch file and graph.py pass it):
                                # the stage/state QoS (reliable, best effort)
    stream_depth: 5000          # stage/current_command, controller/state history
                                # (samples, 1 s); start-up only
    pid:                        # the conventional PID baseline (mode pid)
      p: 0.0                    # proportional gain (A/m)
      i: 0.0                    # integral gain (A/(m s))
      d: 0.0                    # derivative gain (A s/m)
      i_clamp_max: 6.0          # integral term upper clamp (A)
      i_clamp_min: -6.0         # integral term lower clamp (A)
      antiwindup_strategy: none # none, back_calculation or conditional_integration
      tracking_time_constant: 0.0  # back-calculation tracking time (s); 0: auto
