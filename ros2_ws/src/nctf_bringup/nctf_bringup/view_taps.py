"""How the Foxglove view takes a topic's messages: a DDS subscription on a node nobody
spins (the poll takes from it directly), or, composed with the stage, the in-process
handoff (LocalTap); and the QoS of each kind of topic."""

from __future__ import annotations

from collections import deque
from typing import Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def stream_qos() -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.VOLATILE)


def event_qos(depth: int, transient_local: bool) -> QoSProfile:
    """Reliable for the occasional messages (markers, progress, timing): none of them is
    on the control loop, and a KEEP_LAST writer never waits for a reader; transient
    local where the project's publisher is (the experiment markers), so a view started
    mid-experiment still shows the run's start marker."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                                  else DurabilityPolicy.VOLATILE))


class LocalTap:
    """A tap of a topic published in this process (the view composed with the stage):
    the in-process handoff gives each message to `receive` in the loop's thread; `take`
    gives them to the poll thread (deque append and popleft are atomic). A stream keeps
    only the newest, other topics up to `depth`."""

    def __init__(self, stream: bool, depth: int) -> None:
        self._queue: deque[bytes] = deque(maxlen=1 if stream else max(1, depth))

    def receive(self, data: bytes) -> None:
        self._queue.append(data)

    def take(self) -> bytes | None:
        try:
            return self._queue.popleft()
        except IndexError:
            return None


def take(sub: Any) -> bytes | None:
    if isinstance(sub, LocalTap):
        return sub.take()
    with sub.handle:
        got = sub.handle.take_message(sub.msg_type, True)
    return None if got is None else got[0]
