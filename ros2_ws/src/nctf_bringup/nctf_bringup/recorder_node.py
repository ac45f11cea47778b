"""Recorder node: the graph's topics into rosbag2-compatible MCAP bags, by service.

Services ``recorder/start`` (StartRecording: bag_path, topics) and ``recorder/stop``
(StopRecording: bag_path, message_count). Subscriptions to the project's topics exist
from the node's start (raw CDR, reliable, KEEP_ALL: a lagging recorder makes DDS hold
messages back rather than drop them), so a start takes effect at once, with no
discovery delay; messages are only written while a bag is open. A stop waits until the
bag is drained (see nctf_bringup.bag.recording) before it closes the bag. A start naming
the open bag, or a stop naming the bag just closed, is answered as the first was: both
are idempotent when they name their bag, so a client may send the same request again.

Parameters: bag_dir (folder for bags started with bag_path ""), bag_path (start
recording at once when set), compression (zstd, lz4, none), chunk_size, stop_timeout_s,
stop_quiet_s. On its own the node spins a SingleThreadedExecutor; in the composed stage
it shares the stage's EventsExecutor.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from nctf_common import intra_process
from nctf_common.node_main import run_node
from nctf_common.parameters import declare_parameters
from nctf_common.qos import service_qos
from nctf_common.take import take_raw
from nctf_msgs.srv import StartRecording, StopRecording
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .bag.metadata import qos_profile
from .bag.recording import DEFAULT_TOPICS, Recording, TopicSpec
from .bag.writer import WriterError
from .interfaces import interface_class
from .recorder_matching import wait_receiving

_MAX_TAKE = 2000  # messages taken per dispatch, so services and timers still get turns
_PARAMS: dict[str, tuple[Any, str]] = {
    "bag_dir": ("bags", "folder of bags started with an empty bag_path"),
    "bag_path": ("", "if set: start recording to this bag folder at once"),
    "compression": ("zstd", "chunk compression: zstd, lz4 or none"),
    "chunk_size": (1 << 20, "uncompressed bytes per MCAP chunk"),
    "stop_timeout_s": (5.0, "longest wait for in-flight messages on stop (s, wall)"),
    "stop_quiet_s": (0.1, "stop closes once no message came for this long (s, wall)"),
    "match_timeout_s": (10.0, "longest wait on start until every publisher the graph "
                              "lists sends to the recorder (s, wall)"),
}


def subscription_qos(spec: TopicSpec) -> QoSProfile:
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if spec.durability == "transient_local"
                  else DurabilityPolicy.VOLATILE)
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=spec.depth,
                      reliability=ReliabilityPolicy.RELIABLE, durability=durability)


class RecorderNode(Node):
    """Wiring only: subscriptions -> Recording.receive; services -> open/close.

    Composed with the simulator and the controller (nctf_bringup.stage_container), it
    takes their per-sample messages in-process (nctf_common.intra_process): every one,
    with no DDS history in between."""

    def __init__(self, node_name: str = "recorder") -> None:
        super().__init__(node_name)
        declare_parameters(self, _PARAMS)
        self._specs: dict[str, TopicSpec] = dict(DEFAULT_TOPICS)
        self._subs: dict[str, Any] = {}
        self.recording: Recording | None = None
        self._last_stop: StopRecording.Response | None = None  # answered again on a repeat
        for topic in self._specs:
            self._subscribe(topic)
        self.create_service(StartRecording, "recorder/start", self._on_start,
                            qos_profile=service_qos())
        self.create_service(StopRecording, "recorder/stop", self._on_stop,
                            qos_profile=service_qos())
        path = self.get_parameter("bag_path").value
        if path:
            ok, text, _ = self.start(path, [])
            (self.get_logger().info if ok else self.get_logger().error)(text)

    # -- subscriptions -------------------------------------------------------------------
    def _subscribe(self, topic: str) -> None:
        spec = self._specs[topic]
        cls = interface_class(spec.type)

        def on_msg(data: bytes, topic: str = topic) -> None:
            # One executor dispatch costs ~50 us in rclpy, too much for 20k msg/s: take
            # whatever else is queued on this subscription in the same call.
            rec = self.recording
            sub = self._subs[topic]
            n = 0
            while True:
                if rec is not None:
                    rec.receive(topic, data)
                n += 1
                if n >= _MAX_TAKE or (data := take_raw(sub)) is None:
                    return

        def on_local(data: bytes, topic: str = topic) -> None:
            rec = self.recording
            if rec is not None:
                rec.receive(topic, data)

        self._subs[topic] = intra_process.subscription(
            self, cls, topic, on_msg, subscription_qos(spec), local_callback=on_local)

    def _offered_qos(self, topic: str) -> list[dict[str, Any]]:
        """The publishers' QoS as rosbag2 records it; the expected one if none yet."""
        out = []
        for info in self.get_publishers_info_by_topic(topic):
            q = info.qos_profile
            out.append(qos_profile(
                reliability=q.reliability.name.lower(), durability=q.durability.name.lower(),
                history=q.history.name.lower(), depth=int(q.depth)))
        spec = self._specs[topic]
        return out or [qos_profile(durability=spec.durability, depth=spec.depth)]

    # -- start / stop --------------------------------------------------------------------
    def start(self, bag_path: str, topics: list[str]) -> tuple[bool, str, str]:
        """Open a bag; returns (success, message, bag_path).

        A start naming the bag that is open is answered as the first one was (success):
        the same request sent again is the same start. A start without a name, or naming
        another bag, while recording is refused."""
        if self.recording is not None:
            open_path = str(self.recording.path)
            if bag_path and _same_bag(bag_path, open_path):
                return True, f"recording to {open_path} (already: a repeated start)", open_path
            return False, f"already recording to {open_path}", open_path
        names = list(topics) or list(DEFAULT_TOPICS)
        for t in names:
            if t not in self._specs:
                found = dict(self.get_topic_names_and_types()).get(t)
                if not found:
                    return False, f"unknown topic {t}: not a project topic, not in graph", ""
                self._specs[t] = TopicSpec(found[0])
                self._subscribe(t)
        t0 = time.monotonic()
        late, taken = wait_receiving(
            self, {t: (self._subs[t], self._specs[t].stream) for t in names},
            float(self.get_parameter("match_timeout_s").value))
        waited_s = time.monotonic() - t0
        if not bag_path:
            stamp = time.strftime("%Y%m%d_%H%M%S")
            bag_path = str(Path(self.get_parameter("bag_dir").value) / f"nctf_{stamp}")
        table = {t: (self._specs[t].type, self._offered_qos(t), self._specs[t].sim_stamped)
                 for t in names}
        try:
            self.recording = Recording(Path(bag_path), table,
                                       compression=self.get_parameter("compression").value,
                                       chunk_size=int(self.get_parameter("chunk_size").value))
        except (WriterError, OSError) as exc:
            return False, f"cannot open {bag_path}: {exc}", bag_path
        for topic, data in taken:
            self.recording.receive(topic, data)
        text = f"recording {len(names)} topics to {bag_path}"
        if waited_s > 0.05:
            text += f" (waited {waited_s:.2f} s for every publisher to reach it)"
        if late:
            text += f"; not yet receiving from every publisher: {', '.join(late)}"
            self.get_logger().warning(text)
        return True, text, bag_path

    def _on_start(self, request: StartRecording.Request, response: StartRecording.Response
                  ) -> StartRecording.Response:
        response.success, response.message, response.bag_path = self.start(
            request.bag_path, list(request.topics))
        text = f"recorder/start: {response.message}"
        if response.success:  # two call sites: rclpy fixes a site's severity at first use
            self.get_logger().info(text)
        else:
            self.get_logger().warning(text)
        return response

    def _on_stop(self, request: StopRecording.Request, response: StopRecording.Response
                 ) -> StopRecording.Response:
        named = request.bag_path
        if named and not (self.recording and _same_bag(named, str(self.recording.path))):
            last = self._last_stop
            if last is not None and _same_bag(named, last.bag_path):  # a repeat
                response.success, response.bag_path = True, last.bag_path
                response.message_count = last.message_count
                response.message = last.message + " (already: a repeated stop)"
            else:
                response.success = False
                response.message = f"not recording {named}" + (
                    f" (recording {self.recording.path})" if self.recording else "")
            return response
        if self.recording is None:
            response.success, response.message = False, "not recording"
            return response
        closed = self.stop()
        response.success = True
        response.bag_path = str(closed.path)
        response.message_count = closed.message_count
        response.message = f"closed {closed.path}: {closed.message_count} messages (" + \
            ", ".join(f"{k} {v}" for k, v in closed.counts.items()) + ")"
        self._last_stop = StopRecording.Response(
            success=True, message=response.message, bag_path=response.bag_path,
            message_count=response.message_count)
        return response

    def stop(self) -> Any:
        """Drain what is still in flight (Recording.drained), then close the bag.

        The drain takes messages from the subscriptions itself, inside this callback, so
        it needs no second thread and cannot race the executor.
        """
        rec = self.recording
        if rec is None:
            return None
        quiet = float(self.get_parameter("stop_quiet_s").value)
        timeout = float(self.get_parameter("stop_timeout_s").value)
        t0 = time.monotonic()
        while not rec.drained(time.monotonic() - t0, quiet_s=quiet, timeout_s=timeout):
            if not self._take_all(rec):
                time.sleep(0.002)
        return self.close()

    def _take_all(self, rec: Recording) -> int:
        """Take every queued message of every recorded subscription (and deliver a batch
        of what in-process publishers queued); returns how many."""
        n = intra_process.drain(intra_process.DRAIN_BATCH)
        for topic, sub in self._subs.items():
            if topic not in rec.topics:
                continue
            while (data := take_raw(sub)) is not None:
                rec.receive(topic, data)
                n += 1
        return n

    def destroy_node(self) -> None:
        self.close()  # an open bag is closed, not left without its summary
        super().destroy_node()

    def close(self) -> Any:
        """Close the open bag (if any) and return what it holds."""
        rec, self.recording = self.recording, None
        if rec is None:
            return None
        closed = rec.close()
        self.get_logger().info(f"closed {closed.path}: {closed.counts}")
        return closed


def _same_bag(a: str, b: str) -> bool:
    """True if the two paths name the same bag folder."""
    return Path(a).resolve() == Path(b).resolve()


def main(argv: list[str] | None = None) -> int:
    return run_node(RecorderNode, SingleThreadedExecutor, argv)


if __name__ == "__main__":
    sys.exit(main())
