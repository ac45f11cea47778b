"""How the Foxglove view takes a topic's messages: a DDS subscription on a node nobody
spins (the poll takes from it directly), or, composed with the stage, the in-process
handoff (LocalTap); the QoS of each kind of topic; and TapSource, which opens and
closes a topic's tap as view_forwarder asks."""

from __future__ import annotations

from collections import deque
from typing import Any

from nctf_common import intra_process
from nctf_common.take import take_raw
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .bag.recording import DEFAULT_TOPICS
from .interfaces import interface_class
from .view import ChannelPlan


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


class TapSource:
    """Opens a topic's tap when a client subscribes and closes it when the last leaves:
    the in-process handoff where the topic is published in this process, else a raw DDS
    subscription on `node`, which nobody spins (the poll takes from it directly, so a
    5 kHz stream costs no executor dispatch per message)."""

    def __init__(self, node: Node, event_depth: int, log: Any) -> None:
        self._node = node
        self._event_depth = event_depth
        self._log = log

    def open(self, topic: str, plan: ChannelPlan) -> Any:
        if intra_process.local_publishers(topic):
            # composed with the stage: take its messages in-process, so that its
            # publisher sends nothing on DDS for the view (a matched DDS publish costs the
            # 5 kHz loop tens of microseconds a sample)
            local = LocalTap(plan.stream, self._event_depth)
            intra_process.add_local_subscriber(topic, local.receive)
            self._log.info(f"a client subscribed to {topic}: taken in-process")
            return local
        known = DEFAULT_TOPICS.get(topic)
        qos = stream_qos() if plan.stream else event_qos(
            self._event_depth, known is not None and known.durability == "transient_local")
        sub = self._node.create_subscription(
            interface_class(plan.type), topic, lambda _m: None, qos, raw=True)
        self._log.info(f"a client subscribed to {topic}: DDS subscription opened")
        return sub

    def close(self, topic: str, source: Any) -> None:
        if isinstance(source, LocalTap):
            intra_process.remove_local_subscriber(topic, source.receive)
            self._log.info(f"no client on {topic}: in-process tap closed")
        else:
            self._node.destroy_subscription(source)
            self._log.info(f"no client on {topic}: DDS subscription closed")

    @staticmethod
    def take(source: Any) -> bytes | None:
        """The next message a tap holds, or None."""
        if isinstance(source, LocalTap):
            return source.take()
        return take_raw(source)
