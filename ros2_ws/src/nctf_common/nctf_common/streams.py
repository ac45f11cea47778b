"""How deep the per-sample streams' histories are, without ROS (nctf_common.qos builds the
QoS profiles from these; the nodes' parameter tables take the defaults)."""

STREAM_DEPTH = 5000
"""Default history of the per-sample publishers (samples; 1 s at 5 kHz), the nodes'
`stream_depth` parameter: a recorder lagging by up to that much stage time loses
nothing. Deeper costs the other readers: a reliable reader that has fallen behind is
repaired from up to `depth` samples and hears nothing new meanwhile, 20-30 s at the
25000 used before and 1-4 s at 5000 on a loaded 2-core machine; 1000 lost 9 of 150,310
recorded commands in a 30 s soak (docs/faults.md, "The DDS set-up these rest on")."""
COMPOSED_STREAM_DEPTH = 100
"""Default history of the per-sample publishers in the composed stage (20 ms at 5 kHz):
there the loop and the recorder take every sample in-process, and DDS serves only
viewers (`ros2 topic echo`/`hz`, a live view), for which a shallow history is right: a
viewer that lags is sent the newest samples instead of holding the writer to a
backlog. A recorder in another process that must lose nothing asks for more
(`stream_depth`) or records in the stage process (recorder/start)."""
STREAM_DEPTH_MAX = 100_000
"""20 s at 5 kHz: a bound chosen, not measured (25000 already left lagging readers deaf
for 20-30 s)."""
