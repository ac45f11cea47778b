"""QoS of the control loop, the recorded per-sample streams and the services, both ends."""

from __future__ import annotations

from rclpy.qos import QoSProfile, ReliabilityPolicy

from .streams import COMPOSED_STREAM_DEPTH, STREAM_DEPTH, STREAM_DEPTH_MAX

__all__ = [
    "COMPOSED_STREAM_DEPTH", "SERVICE_DEPTH", "STREAM_DEPTH", "STREAM_DEPTH_MAX",
    "control_loop_qos", "service_qos", "stream_depth_default", "stream_qos",
]

def stream_depth_default() -> int:
    """STREAM_DEPTH for a node of its own, COMPOSED_STREAM_DEPTH in the composed stage."""
    from . import intra_process

    return COMPOSED_STREAM_DEPTH if intra_process.enabled() else STREAM_DEPTH


def stream_qos(depth: int = STREAM_DEPTH) -> QoSProfile:
    """Publishers of the per-sample topics: reliable, `depth` samples deep. ValueError
    naming the parameter for a depth outside 1..STREAM_DEPTH_MAX."""
    if isinstance(depth, bool) or not isinstance(depth, int) or not (
            1 <= depth <= STREAM_DEPTH_MAX):
        raise ValueError(f"stream_depth {depth!r}: expected an integer number of samples "
                         f"from 1 to {STREAM_DEPTH_MAX}")
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


SERVICE_DEPTH = 1000
"""History of the project's service servers and clients (requests and responses), as
rclpy's parameter services have. rmw_fastrtps sends every response of a service to every
client's response reader, each client keeping its own; with the default depth of 10 a
client's own response is dropped when more than ten responses arrive before it takes
it. Measured with four plain rclpy clients calling one service (half of them through a
client made for the call): 5 of 3,200 responses lost in each of two runs at depth 10,
none in two runs with the clients at 1000 (none either with only the clients deep; the
server deep and the clients at 10 lost 3). docs/faults.md, "Service calls"."""


def service_qos() -> QoSProfile:
    """The services' QoS: reliable, volatile, SERVICE_DEPTH deep (see there)."""
    return QoSProfile(depth=SERVICE_DEPTH, reliability=ReliabilityPolicy.RELIABLE)


TIME_MODES = ("lockstep", "realtime")


def control_loop_qos(time_mode: str) -> QoSProfile:
    """The two subscriptions that close the loop (the controller's stage/state, the
    simulator's stage/current_command), one deep: only the newest message matters.

    lockstep: reliable (one message in flight; a lost one would stall the stage until
    the simulator's resend). realtime: best effort. A reliable reader that fell behind (a
    restarted controller on a loaded machine) was sent the backlog and answered samples
    seconds old, which the simulator's watchdog rightly ignores; a retransmitted command
    is late anyway. Best effort delivers the newest.
    """
    if time_mode not in TIME_MODES:
        raise ValueError(f"time_mode {time_mode!r}: expected {' or '.join(TIME_MODES)}")
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE
                      if time_mode == "lockstep" else ReliabilityPolicy.BEST_EFFORT)
