"""One recording session: the writer plus the bookkeeping a recorder needs; no rclpy.

Kept apart from the node so that the node only wires subscriptions to ``receive`` and a
timer to ``drained``, and so that a publishing node can record its own messages
in-process through the same class (``receive`` on each message it publishes).

Stop policy: messages published before a stop request can still be in flight (DDS
queues, a lagging recorder). ``drained`` says when closing loses nothing the
experiment needs: every run whose start marker was recorded has its stop marker, and
every stamped topic has reached the stamp of the last stop marker; or no message came
for ``quiet_s`` (an idle graph); never later than ``timeout_s``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

from .schemas import message_definition
from .writer import BagWriter, ClosedBag, cdr_stamp_ns

__all__ = ["DEFAULT_TOPICS", "MARKER_TOPIC", "Recording", "TopicSpec"]

_monotonic = time.monotonic

MARKER_TOPIC = "/experiment_markers"
_MARKER_TYPE = "nctf_msgs/msg/ExperimentMarker"


@dataclass(frozen=True)
class TopicSpec:
    """A topic the project records: type, QoS, whether its header is sim time, and
    whether its publishers send without pause (one message per stage sample)."""

    type: str
    durability: str = "volatile"
    depth: int = 1000
    sim_stamped: bool = True
    stream: bool = False


# The graph's topics (all reliable). /tuner/progress is stamped with wall time, so its
# log time is the bag's latest sim time instead.
DEFAULT_TOPICS: dict[str, TopicSpec] = {
    "/stage/state": TopicSpec("nctf_msgs/msg/StageState", stream=True),
    "/stage/truth": TopicSpec("nctf_msgs/msg/StageTruth", stream=True),
    "/stage/current_command": TopicSpec("nctf_msgs/msg/CurrentCommand", stream=True),
    "/controller/state": TopicSpec("nctf_msgs/msg/ControllerState", stream=True),
    "/reference": TopicSpec("nctf_msgs/msg/PositionReference", depth=100),
    "/stage/timing": TopicSpec("nctf_msgs/msg/TimingStats", depth=100),
    "/clock": TopicSpec("rosgraph_msgs/msg/Clock", stream=True),
    "/tuner/progress": TopicSpec("nctf_msgs/msg/Progress", depth=100, sim_stamped=False),
    MARKER_TOPIC: TopicSpec(_MARKER_TYPE, durability="transient_local",
                            depth=100),
}


@lru_cache(maxsize=1)
def _marker_store() -> Any:
    """rosbags typestore for ExperimentMarker, from its installed definition."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(message_definition(_MARKER_TYPE), _MARKER_TYPE))
    return store


@dataclass(slots=True)
class _Seen:
    """Per topic: its channel, whether its stamp is sim time, what came so far."""

    channel_id: int
    stamped: bool
    received: int = 0
    last_stamp_ns: int = -1


@dataclass
class Recording:
    """An open bag and what has been received for it.

    ``topics`` maps each topic to its (type, offered QoS profiles, sim_stamped).
    """

    path: Path
    topics: Mapping[str, tuple[str, Sequence[Mapping[str, Any]], bool]]
    compression: str = "zstd"
    chunk_size: int = 1 << 20
    _writer: BagWriter = field(init=False, repr=False)
    _seen: dict[str, _Seen] = field(init=False, repr=False, default_factory=dict)
    _open_runs: set[str] = field(init=False, repr=False, default_factory=set)
    _last_stop_ns: int = field(init=False, default=-1)
    _last_rx: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        self.path = Path(self.path)
        self._writer = BagWriter(self.path, compression=self.compression,
                                 chunk_size=self.chunk_size)
        for name, (typ, qos, stamped) in self.topics.items():
            cid = self._writer.add_topic(name, typ, qos, stamped=stamped)
            self._seen[name] = _Seen(cid, bool(stamped))
        self._stamped = [n for n, s in self._seen.items() if s.stamped]
        self._write = self._writer.write
        self._last_rx = time.monotonic()

    def receive(self, topic: str, data: bytes) -> None:
        """Count and write one serialized message of ``topic``.

        Runs per message at 20,000+ messages/s beside the control loop: kept to a few
        attribute updates around ``BagWriter.write`` (scripts/bench_bag_write.py).
        """
        seen = self._seen[topic]
        seen.received += 1
        self._last_rx = _monotonic()
        t = self._write(seen.channel_id, data)
        if seen.stamped and t > seen.last_stamp_ns:
            seen.last_stamp_ns = t
        if topic == MARKER_TOPIC:
            self._track_marker(data)

    def _track_marker(self, data: bytes) -> None:
        m = _marker_store().deserialize_cdr(data, _MARKER_TYPE)  # rare: 2 per run
        if m.phase == "start":
            self._open_runs.add(m.run_id)
        elif m.phase == "stop":
            self._open_runs.discard(m.run_id)
            self._last_stop_ns = max(self._last_stop_ns, cdr_stamp_ns(data))
        # Also as an MCAP metadata record, so tools that list metadata see each run.
        self._writer.add_metadata(f"experiment/{m.run_id}/{m.phase}", {
            "experiment": m.experiment, "run_id": m.run_id, "phase": m.phase,
            "stamp_ns": str(cdr_stamp_ns(data)), "parameters_yaml": m.parameters_yaml,
            "result_yaml": m.result_yaml, "success": str(bool(m.success)).lower(),
        }, custom=False)

    def received(self) -> dict[str, int]:
        """Messages received per topic."""
        return {n: s.received for n, s in self._seen.items()}

    def drained(self, elapsed_s: float, *, quiet_s: float = 0.1, min_s: float = 0.05,
                timeout_s: float = 5.0) -> bool:
        """True when a stop requested ``elapsed_s`` ago can close the bag (module doc)."""
        if elapsed_s >= timeout_s:
            return True
        if time.monotonic() - self._last_rx >= quiet_s:
            return True
        if elapsed_s < min_s or self._open_runs:
            return False
        return all(self._seen[n].last_stamp_ns >= self._last_stop_ns
                   for n in self._stamped if self._seen[n].received)

    def close(self) -> ClosedBag:
        """Close the bag; metadata.yaml gets the written counts (== received)."""
        return self._writer.close(extra_counts=self.received())
