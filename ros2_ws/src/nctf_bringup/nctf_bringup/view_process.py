"""What the Foxglove view asks of its process so that it never slows the loop: idle
priority for its threads, and Fast DDS over UDP instead of shared memory."""

from __future__ import annotations

import os
from pathlib import Path


def idle_priority() -> int:
    """Put every thread of this process at SCHED_IDLE; returns how many.

    Why: on the two-core machine a reader of /stage/state wakes at 5 kHz, and every
    wake-up preempted the simulator or the controller in the middle of a lockstep round
    trip (the rate halved with /stage/state subscribed). An idle-priority thread runs
    only on a core nobody else wants, so the loop keeps its cores; the view then
    forwards less when the machine is busy, never slows the stage. Threads started later
    (a service call's participant) inherit it from the thread that starts them."""
    n = 0
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setscheduler(int(tid), os.SCHED_IDLE, os.sched_param(0))
            n += 1
        except (OSError, AttributeError):
            continue
    return n


def udp_only_transport(env: dict[str, str]) -> str:
    """Give this process Fast DDS over UDP on 127.0.0.1 only (the project's loopback
    profile, docs/security.md), unless NCTF_VIEW_TRANSPORT=default; returns what it did.

    Why: over shared memory a writer's sample stays referenced in its segment until
    every reader's process has taken it in, so a view that falls behind (it runs at idle
    priority, on a busy machine) held back the simulator's and the controller's writers:
    with /stage/state subscribed the lockstep rate halved. Over UDP a reader that falls
    behind loses datagrams in its own socket; the writer's send never waits. The graph's
    nodes talk to it over 127.0.0.1 whatever their own mode (docs/security.md)."""
    if env.get("NCTF_VIEW_TRANSPORT", "udp") != "udp":
        return "the process's own DDS transports (NCTF_VIEW_TRANSPORT)"
    if env.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp") != "rmw_fastrtps_cpp":
        return f"the default transports of {env['RMW_IMPLEMENTATION']}"
    from ament_index_python.packages import get_package_share_directory

    profile = Path(get_package_share_directory("nctf_bringup")) / "config" / \
        "fastdds_loopback_udp.xml"
    if not profile.is_file():
        return f"the default transports ({profile} is missing)"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"  # rmw reads the profile's only so
    return "UDP on 127.0.0.1 only (no shared memory)"
