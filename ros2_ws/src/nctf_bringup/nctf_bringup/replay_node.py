"""Replay node: republish a bag's topics on sim time, as recorded.

The serialized messages are published as they are (no deserialisation), in log-time
order, with the recorded QoS (reliability and durability of the first offered profile).
Timing: rate 1.0 keeps the recorded spacing of the log times (sim time) in wall time,
rate r plays r times faster, rate 0 as fast as possible. Time: a bag that has /clock
replays it; a bag without one gets /clock from the messages' log times (at most every
``clock_period_s`` of sim time), so subscribers with use_sim_time follow the bag.

Parameters: bag (folder), rate, topics (empty: all), wait_subscribers (wait until every
replayed topic has this many subscribers, with wait_timeout_s), clock_period_s.
Exits when the bag is done and every reader has acknowledged it.
"""

from __future__ import annotations

import sys
import time
from typing import Any

import rclpy
import yaml
from nctf_common.parameters import declare_parameters
from rclpy._rclpy_pybind11 import RCLError
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .bag import schemas
from .bag.reader import BagError, BagReader
from .interfaces import interface_class

_PARAMS: dict[str, tuple[Any, str]] = {
    "bag": ("", "bag folder to replay"),
    "rate": (1.0, "playback rate: 1 recorded timing, r times faster, 0 as fast as possible"),
    "topics": ([""], "topics to replay; empty: all"),
    "wait_subscribers": (0, "wait until each replayed topic has this many subscribers"),
    "wait_timeout_s": (30.0, "longest wait for subscribers and acknowledgements (s)"),
    "clock_period_s": (1e-3, "sim-time period of the generated /clock (bags without one)"),
}


def publisher_qos(metadata: dict[str, str]) -> QoSProfile:
    """Reliability/durability of the first offered QoS profile recorded for a channel."""
    profiles = yaml.safe_load(metadata.get("offered_qos_profiles", "") or "[]") or []
    first = profiles[0] if profiles else {}
    rel = (ReliabilityPolicy.BEST_EFFORT if first.get("reliability") == "best_effort"
           else ReliabilityPolicy.RELIABLE)
    dur = (DurabilityPolicy.TRANSIENT_LOCAL if first.get("durability") == "transient_local"
           else DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1000, reliability=rel,
                      durability=dur)


def check_types(topics: dict[str, Any]) -> None:
    """Raise BagError if a topic's recorded type hash is not the installed type's: its
    bytes would be published under the installed type and misread by every subscriber
    (a bag recorded before a message changed, e.g. StageState's reset_count)."""
    for name, t in topics.items():
        recorded = t.metadata.get("topic_type_hash", "")
        if not recorded:
            continue  # a bag without hashes (older rosbag2): nothing to compare
        try:
            installed = schemas.type_hash(t.type)
        except schemas.SchemaError as exc:
            raise BagError(f"{name}: {exc}") from exc
        if recorded != installed:
            raise BagError(
                f"{name}: the bag's {t.type} ({recorded[:18]}...) is not the installed one "
                f"({installed[:18]}...): recorded with another version of the message, its "
                "bytes would be misread; replay it with the version that recorded it "
                "(its definition is in the bag's schema)")


class ReplayNode(Node):
    """Wiring only: bag messages -> raw publishes, paced by their log times."""

    def __init__(self) -> None:
        super().__init__("replay")
        declare_parameters(self, _PARAMS)
        self.bag = BagReader(self.get_parameter("bag").value)
        for p in self.bag.problems:
            self.get_logger().warning(p)
        wanted = [t for t in self.get_parameter("topics").value if t]
        self.topics = {n: t for n, t in self.bag.topics.items()
                       if (not wanted or n in wanted) and t.message_count > 0}
        if wanted:
            self.bag.require(wanted)
        check_types(self.topics)
        self.pubs = {n: self.create_publisher(interface_class(t.type), n,
                                              publisher_qos(t.metadata))
                     for n, t in self.topics.items()}
        self.clock_pub = None
        if "/clock" not in self.pubs:  # no recorded clock replayed: make one
            from rosgraph_msgs.msg import Clock

            self.clock_pub = self.create_publisher(
                Clock, "/clock", QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
        self.published = dict.fromkeys(self.pubs, 0)

    def wait_subscribers(self) -> bool:
        need = int(self.get_parameter("wait_subscribers").value)
        deadline = time.monotonic() + float(self.get_parameter("wait_timeout_s").value)
        while any(p.get_subscription_count() < need for p in self.pubs.values()):
            if time.monotonic() > deadline:
                return False
            rclpy.spin_once(self, timeout_sec=0.01)
        return True

    def play(self) -> dict[str, int]:
        """Publish the whole bag; returns messages published per topic."""
        from rosgraph_msgs.msg import Clock

        rate = float(self.get_parameter("rate").value)
        clock_ns = int(float(self.get_parameter("clock_period_s").value) * 1e9)
        clock = Clock()
        next_clock = None
        t_wall0 = time.monotonic()
        t_bag0 = None
        for i, m in enumerate(self.bag.messages(list(self.pubs))):
            if t_bag0 is None:
                t_bag0 = m.log_time_ns
            if rate > 0:
                due = t_wall0 + (m.log_time_ns - t_bag0) / 1e9 / rate
                while (left := due - time.monotonic()) > 0:
                    if left > 0.002:  # sleep coarse, spin the last ms for a sharp edge
                        time.sleep(left - 0.001)
            if self.clock_pub is not None and (next_clock is None or m.log_time_ns >= next_clock):
                clock.clock.sec, clock.clock.nanosec = divmod(m.log_time_ns, 1_000_000_000)
                self.clock_pub.publish(clock)
                next_clock = m.log_time_ns + clock_ns
            self._publish(m.topic, m.data)
            self.published[m.topic] += 1
            if i % 1000 == 0:
                rclpy.spin_once(self, timeout_sec=0.0)
        timeout = Duration(seconds=float(self.get_parameter("wait_timeout_s").value))
        for name, p in self.pubs.items():
            if not p.wait_for_all_acked(timeout):
                self.get_logger().warning(f"{name}: not every message acknowledged")
        return self.published

    def _publish(self, topic: str, data: bytes, tries: int = 100) -> None:
        """Publish, retrying while a reliable keep-all writer is blocked by a lagging
        reader (Fast DDS gives up after its blocking time and rclpy raises): a slow
        subscriber delays the replay, it does not lose messages."""
        for _ in range(tries - 1):
            try:
                self.pubs[topic].publish(data)
                return
            except RCLError:
                rclpy.spin_once(self, timeout_sec=0.01)
        self.pubs[topic].publish(data)


def main(argv: list[str] | None = None) -> int:
    rclpy.init(args=argv if argv is not None else sys.argv)
    node = None
    try:
        node = ReplayNode()
        if not node.wait_subscribers():
            node.get_logger().error("subscribers did not appear in time")
            return 1
        counts = node.play()
        node.get_logger().info(f"replayed {node.bag.path}: {counts}")
        print(yaml.safe_dump({"replayed": counts}), flush=True)
    except BagError as exc:
        print(f"replay: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
