"""Intra-process delivery between nodes composed in one process (rclcpp's intra-process
communication, done for rclpy and the project's raw CDR messages).

Why: every per-sample message that crosses DDS costs rclpy a publish, a take and a
dispatch (36-66 us a hop here), which caps a two-node loop near 2.3x real time even
inside one process. When the subscriber lives in the same process, the bytes can be
handed over directly; DDS is used only for subscribers outside the process (the
publisher's matched count), so `ros2 topic echo`, a separate recorder or a live view
still see every message.

How:
- `enable()` (called by a composing executable before rclpy.init) turns the handoff on
  and gives the process's DDS participant Fast DDS's `fastdds.ignore_local_endpoints`,
  so the nodes' own DDS endpoints never match each other: nothing is delivered twice,
  and a publisher's matched count is the number of readers outside the process.
- `publisher()` / `subscription()` are what the nodes create instead of rclpy's. Without
  `enable()` they are rclpy's own, and the DDS path is exactly as before.
- Delivery is deferred, never nested: `publish` queues the bytes for the in-process
  subscribers and `drain()` (the composed spin loop, `spin_once()`) calls them in order. A
  callback that publishes only queues, so a lockstep loop does not recurse and no node
  lock is held when another node's callback runs.
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

from rclpy.event_handler import PublisherEventCallbacks
from rclpy.serialization import serialize_message

Callback = Callable[[bytes], None]

_FASTDDS_NS = "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"
PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"
DRAIN_BATCH = 256
"""Messages delivered per turn of the composed spin loop before the executor gets one
turn (services, timers): about 5-10 ms of a lockstep loop."""


class _Topic:
    """One topic's in-process subscribers, as a tuple replaced whole on a change (a view
    may subscribe from a thread of its own while the loop delivers), and publishers."""

    __slots__ = ("subscribers", "publishers")

    def __init__(self) -> None:
        self.subscribers: tuple[Callback, ...] = ()
        self.publishers = 0


class _Bus:
    """The process's in-process topics by resolved name, and the queue."""

    def __init__(self) -> None:
        self.enabled = False
        self.topics: dict[str, _Topic] = {}
        self.queue: deque[tuple[tuple[Callback, ...], bytes]] = deque()
        self._draining = False

    def topic(self, name: str) -> _Topic:
        return self.topics.setdefault(name, _Topic())

    def post(self, subscribers: tuple[Callback, ...], data: bytes) -> None:
        """Queue `data` for `subscribers`. Only the spinning thread publishes in the
        composed nodes (their callbacks and the realtime tick), so it drains next."""
        self.queue.append((subscribers, data))

    def drain(self, max_messages: int | None = None) -> int:
        """Deliver queued messages in order (at most max_messages); returns how many.
        A drain inside a delivery (a callback that drains) returns 0 at once."""
        if self._draining:
            return 0
        self._draining = True
        n = 0
        try:
            q = self.queue
            while q and (max_messages is None or n < max_messages):
                subs, data = q.popleft()
                for cb in subs:
                    cb(data)
                n += 1
        finally:
            self._draining = False
        return n


BUS = _Bus()


def enabled() -> bool:
    return BUS.enabled


def composed_profile(base: str | None, out_dir: Path) -> Path:
    """A Fast DDS profiles file: `base` (a file, or none) with the default participant
    profile given `fastdds.ignore_local_endpoints` (one is added if it has none)."""
    ET.register_namespace("", _FASTDDS_NS)
    ns = {"f": _FASTDDS_NS}
    if base:
        tree = ET.parse(base)
        root = tree.getroot()
    else:
        root = ET.Element(f"{{{_FASTDDS_NS}}}profiles")
        tree = ET.ElementTree(root)
    tag = root.tag.split("}")[0] + "}" if root.tag.startswith("{") else ""
    part = next((p for p in root.iter(f"{tag}participant")
                 if p.get("is_default_profile") == "true"), None)
    if part is None:
        part = ET.SubElement(root, f"{tag}participant",
                             profile_name="nctf_composed", is_default_profile="true")
    rtps = part.find(f"{tag}rtps") if tag else part.find("rtps")
    if rtps is None:
        rtps = ET.SubElement(part, f"{tag}rtps")
    policy = rtps.find(f"{tag}propertiesPolicy")
    if policy is None:
        policy = ET.SubElement(rtps, f"{tag}propertiesPolicy")
    props = policy.find(f"{tag}properties")
    if props is None:
        props = ET.SubElement(policy, f"{tag}properties")
    for prop in props.findall(f"{tag}property", ns if tag else None):
        name = prop.find(f"{tag}name")
        if name is not None and name.text == "fastdds.ignore_local_endpoints":
            props.remove(prop)
    prop = ET.SubElement(props, f"{tag}property")
    ET.SubElement(prop, f"{tag}name").text = "fastdds.ignore_local_endpoints"
    ET.SubElement(prop, f"{tag}value").text = "true"
    out_dir.mkdir(parents=True, exist_ok=True)
    fd, path = tempfile.mkstemp(prefix="nctf_composed_", suffix=".xml", dir=out_dir)
    with os.fdopen(fd, "wb") as fh:
        tree.write(fh, encoding="UTF-8", xml_declaration=True)
    return Path(path)


def enable() -> Path:
    """Turn the handoff on for this process; call before rclpy.init (the participant
    reads its profile when it is made). Returns the profile file it wrote."""
    base = os.environ.get(PROFILES_ENV) or None
    if base and not Path(base).is_file():
        raise FileNotFoundError(f"{PROFILES_ENV}={base}: no such file")
    ros_home = Path(os.environ.get("ROS_HOME") or Path.home() / ".ros")
    path = composed_profile(base, ros_home / "nctf")
    os.environ[PROFILES_ENV] = str(path)
    BUS.enabled = True
    return path


class LoopPublisher:
    """An rclpy publisher whose in-process subscribers get the bytes directly; DDS
    carries the message only when a reader outside the process is matched.

    The matched count is kept from the publisher's `matched` event (rmw's matched
    status), not asked for on every publish (a few microseconds a call, four calls a
    sample)."""

    def __init__(self, topic: _Topic) -> None:
        self.dds: Any = None
        self.remote = 0  # readers outside the process (local ones are never matched)
        self._topic = topic  # the bus's own: subscribers added later count

    def on_matched(self, info: Any) -> None:
        self.remote = int(info.current_count)

    def publish(self, msg: bytes | Any) -> None:
        subs = self._topic.subscribers
        if subs:
            BUS.post(subs, msg if isinstance(msg, bytes) else serialize_message(msg))
        if self.remote:
            self.dds.publish(msg)

    def get_subscription_count(self) -> int:
        """Readers outside the process plus in-process subscribers."""
        return self.dds.get_subscription_count() + len(self._topic.subscribers)

    @property
    def topic_name(self) -> str:
        return self.dds.topic_name


def publisher(node: Any, msg_type: Any, topic: str, qos: Any) -> Any:
    """A publisher of `topic`: rclpy's, or with the handoff on a LoopPublisher."""
    if not BUS.enabled:
        return node.create_publisher(msg_type, topic, qos)
    t = BUS.topic(node.resolve_topic_name(topic))
    loop = LoopPublisher(t)
    loop.dds = node.create_publisher(msg_type, topic, qos, event_callbacks=(
        PublisherEventCallbacks(matched=loop.on_matched)))
    loop.remote = loop.dds.get_subscription_count()
    t.publishers += 1
    return loop


def subscription(node: Any, msg_type: Any, topic: str, callback: Callback, qos: Any,
                 local_callback: Callback | None = None) -> Any:
    """A raw subscription of `topic` (callback takes CDR bytes); with the handoff on,
    local_callback (default: callback) also takes the in-process publishers' messages.
    The DDS subscription is always made: publishers outside the process reach it, and
    the graph shows it."""
    sub = node.create_subscription(msg_type, topic, callback, qos, raw=True)
    if BUS.enabled:
        add_local_subscriber(sub.topic_name, local_callback or callback)
    return sub


def add_local_subscriber(topic: str, callback: Callback) -> None:
    """Take a resolved topic's in-process messages (no DDS subscription: a reader that
    needs only what this process publishes, as the live view composed here)."""
    t = BUS.topic(topic)
    t.subscribers = (*t.subscribers, callback)


def remove_local_subscriber(topic: str, callback: Callback) -> None:
    t = BUS.topic(topic)
    t.subscribers = tuple(cb for cb in t.subscribers if cb is not callback)


def local_publishers(topic: str) -> int:
    """In-process publishers of a resolved topic name (0 without the handoff)."""
    t = BUS.topics.get(topic) if BUS.enabled else None
    return t.publishers if t is not None else 0


def drain(max_messages: int | None = None) -> int:
    """Deliver what is queued (see _Bus.drain)."""
    return BUS.drain(max_messages)


def spin_once(executor: Any, timeout_sec: float) -> None:
    """One turn of a composed spin loop: deliver up to DRAIN_BATCH queued messages and
    give the executor a turn without waiting, or, with nothing queued, wait for an
    executor event for up to timeout_sec (its callback may queue more)."""
    if BUS.queue:
        BUS.drain(DRAIN_BATCH)
        executor.spin_once(timeout_sec=0.0)
    else:
        executor.spin_once(timeout_sec=timeout_sec)
