"""Foxglove live view: the graph's topics over the Foxglove WebSocket protocol.

``ros2 run nctf_bringup foxglove_view`` (``graph.py up --view``) serves
ws://127.0.0.1:8765 (foxglove-sdk's server: subprotocol ``foxglove.sdk.v1``, the
Foxglove WebSocket protocol under its current name, as foxglove_bridge 3.x). Every
topic in the graph is advertised as a ``cdr`` channel with its ``ros2msg`` schema (the
recorder's, nctf_bringup.bag.schemas), found by listing the graph every
``discovery_period_s``; a replay's topics appear the same way. The CDR bytes are
forwarded as DDS delivered them, never decoded (as foxglove_bridge does).

Cost to the loop: a topic gets a DDS subscription only while a client subscribes to
its channel (none: no extra reader on any writer), on a node that is never spun
(``_taps``), so nothing is pushed through Python per message; a timer takes from them at
``max_rate_hz``. A per-sample stream is best effort, depth 1: the newest sample per poll
is forwarded, the rest are overwritten inside DDS (``view.Tap``), and a slow view or
browser can never hold the loop's writers back. The other topics (none of them on the
loop) are reliable, depth ``event_depth``, and forwarded whole.

Services: the graph's own services (tuner/*, stage/*, controller/*, recorder/*) are
offered to Foxglove's Service Call panel with CDR request/response schemas, and
Foxglove's parameter view gets and sets the graph nodes' parameters as
``/<node>.<name>`` (view_calls). The node only wires: the channel planning and rate
limiting are nctf_bringup.view, the taps view_taps, the process set-up view_process.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import Any

import foxglove
import rclpy
from foxglove import Schema
from foxglove.channel import Channel
from foxglove.websocket import (
    Capability,
    MessageSchema,
    Parameter,
    ServerListener,
    Service,
    ServiceSchema,
)
from nctf_common import intra_process
from nctf_common.node_main import run_node
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from . import view
from .bag.recording import DEFAULT_TOPICS
from .recorder_node import message_class
from .view_calls import GraphCalls
from .view_process import idle_priority, udp_only_transport
from .view_taps import LocalTap, event_qos, stream_qos, take

_PARAMS: dict[str, tuple[Any, str]] = {
    "host": ("127.0.0.1", "address to serve on; 0.0.0.0 reaches the network "
                          "(docs/security.md: anyone reaching it can command the stage)"),
    "port": (8765, "WebSocket port (0: any free port, written to the log)"),
    "max_rate_hz": (100.0, "per-topic rate of the per-sample streams: the newest sample "
                           "is forwarded this often (the poll rate of every topic)"),
    "stream_topics": (list(view.DEFAULT_STREAMS), "per-sample topics (rate-limited)"),
    "exclude_topics": (list(view.DEFAULT_EXCLUDE), "topics never advertised"),
    "event_depth": (100, "queue depth of the other (event) topics' subscriptions"),
    "discovery_period_s": (1.0, "how often the graph's topics and services are listed"),
    "services": (True, "offer the graph's services to Foxglove's Service Call panel"),
    "parameters": (True, "offer the graph nodes' parameters to Foxglove"),
    "service_timeout_s": (600.0, "longest wait for a service call's answer"),
    "message_backlog": (1024, "messages buffered per client before the oldest is dropped"),
    "status_period_s": (10.0, "how often the forwarded rates are logged (0: never)"),
    "idle_priority": (True, "run every thread of the view at SCHED_IDLE, so that its "
                            "DDS, poll and WebSocket threads never preempt the loop"),
}


class FoxgloveViewNode(Node):
    """Wiring only: graph listing -> channels; client subscriptions -> DDS taps; a poll
    thread -> Channel.log of the taps' bytes; Foxglove service calls -> graph calls."""

    def __init__(self) -> None:
        super().__init__("foxglove_view")
        for name, (default, text) in _PARAMS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=text))
        p = {n: self.get_parameter(n).value for n in _PARAMS}
        self.max_rate_hz = float(p["max_rate_hz"])
        if self.max_rate_hz <= 0:
            raise ValueError(f"max_rate_hz = {self.max_rate_hz} must be > 0")
        self.streams = [t for t in p["stream_topics"] if t]
        self.exclude = [t for t in p["exclude_topics"] if t]
        self.event_depth = int(p["event_depth"])
        # Subscriptions live on a node nobody spins: the poll takes from them directly,
        # so a 5 kHz stream costs no executor dispatch per message.
        self._taps_node = rclpy.create_node(
            "_foxglove_view_taps", context=self.context, use_global_arguments=False,
            start_parameter_services=False)
        self.plans: dict[str, view.ChannelPlan] = {}
        self.channels: dict[str, Channel] = {}
        self.taps: dict[str, tuple[Any, view.Tap]] = {}
        self.skipped: dict[str, str] = {}
        self.sim_clock = view.SimClock()
        self._sent_time = -1
        self._meter = view.RateMeter()
        self._last_status = time.monotonic()
        self._offered: dict[str, str] = {}
        self._listed: list = []
        self._listed_services: list = []
        self._unserved = False
        self._offered_skipped: dict[str, str] = {}
        self.calls = GraphCalls(self.context.get_domain_id(), self.get_logger(),
                                self._graph_nodes, float(p["service_timeout_s"]))
        self._lock = threading.Lock()  # channels and taps: discovery vs the poll thread
        caps = [Capability.Time]
        if p["services"]:
            caps.append(Capability.Services)
        if p["parameters"]:
            caps.append(Capability.Parameters)
        try:
            self.server = foxglove.start_server(
                name="nctf_stage", host=str(p["host"]), port=int(p["port"]),
                capabilities=caps, supported_encodings=["cdr"],
                server_listener=_Listener(self),
                message_backlog_size=int(p["message_backlog"]))
        except Exception as exc:  # the SDK raises its own error types
            self._taps_node.destroy_node()
            raise ServeError(f"cannot serve on {p['host']}:{p['port']}: {exc}") from exc
        self.get_logger().info(
            f"Foxglove WebSocket server on ws://{p['host']}:{self.server.port} "
            f"(max_rate_hz {self.max_rate_hz:g} per stream topic)")
        self.discover()
        self.create_timer(float(p["discovery_period_s"]), self.discover)
        # The taps are followed and polled by a thread of their own, not by executor
        # timers: with timers the view took about 10% of a core for one subscribed
        # stream, with the thread 6.5% (the rest is DDS receiving the 5 kHz samples).
        # The executor keeps discovery and the parameter services.
        self._status_period = float(p["status_period_s"])
        self._running = threading.Event()
        self._running.set()
        self._closed = False
        self._poller = threading.Thread(target=self._poll_loop, name="foxglove_view_poll",
                                        daemon=True)
        self._poller.start()
        if p["idle_priority"] and intra_process.enabled():
            # every thread of the stage process, its 5 kHz loop among them, would go idle
            self.get_logger().info("composed with the stage: idle_priority not applied")
        elif p["idle_priority"]:
            n = idle_priority()
            self.get_logger().info(f"{n} threads at idle priority (SCHED_IDLE)")

    # -- channels ------------------------------------------------------------------------
    def discover(self) -> None:
        """Advertise the graph's topics (new ones, or one whose type changed); nothing
        is planned again while the graph's lists are unchanged."""
        topics = sorted((n, tuple(t)) for n, t in self.get_topic_names_and_types())
        if topics != self._listed:
            self._listed = topics
            with self._lock:
                self._plan(topics)
        if self.get_parameter("services").value:
            services = sorted((n, tuple(t)) for n, t in self.get_service_names_and_types())
            if services != self._listed_services or self._unserved:
                self._listed_services = services
                self._discover_services(services)

    def _plan(self, topics: list[tuple[str, tuple[str, ...]]]) -> None:
        plans, skipped = view.plan_channels(topics, streams=self.streams,
                                            exclude=self.exclude)
        for topic, why in skipped.items():
            if self.skipped.get(topic) != why and why != "excluded":
                self.get_logger().warning(f"not advertising {topic}: {why}")
        self.skipped = skipped
        for topic, plan in plans.items():
            old = self.plans.get(topic)
            if old is not None and old.type == plan.type:
                continue
            if old is not None:  # the type changed: a new channel with the new schema
                self._close_tap(topic)
                self.channels.pop(topic).close()
            self.plans[topic] = plan
            self.channels[topic] = Channel(
                topic, message_encoding="cdr",
                schema=Schema(name=plan.type, encoding="ros2msg",
                              data=plan.schema.encode("utf-8")))
            self.get_logger().info(f"advertising {topic} ({plan.type}"
                                   f"{', rate-limited' if plan.stream else ''})")

    def _discover_services(self, services: list[tuple[str, tuple[str, ...]]]) -> None:
        # The graph also lists services that only have clients (the tuner's of
        # recorder/*): offered only where a server answers, looked at again next time.
        served, self._unserved = [], False
        for n, t in services:
            if n in self._offered:
                continue
            if self.count_services(n) > 0:
                served.append((n, t))
            elif n.startswith(view.SERVICE_PREFIXES):
                self._unserved = True
        found, skipped = view.service_plan(served)
        for name, why in skipped.items():
            if self._offered_skipped.get(name) != why:
                self.get_logger().warning(f"not offering service {name}: {why}")
        self._offered_skipped.update(skipped)
        new = sorted(found)
        if not new:
            return
        self.server.add_services([self._service(n, *found[n]) for n in new])
        for n in new:
            self._offered[n] = found[n][0]
        self.get_logger().info(f"offering services {', '.join(sorted(new))}")

    def _service(self, name: str, type_name: str, req: str, res: str) -> Service:
        def schema(suffix: str, text: str) -> MessageSchema:
            return MessageSchema(encoding="cdr", schema=Schema(
                name=f"{type_name}_{suffix}", encoding="ros2msg", data=text.encode()))

        return Service(name, schema=ServiceSchema(
            type_name, request=schema("Request", req), response=schema("Response", res)),
            handler=lambda request, n=name, t=type_name: self.calls.call(n, t, request))

    # -- forwarding ----------------------------------------------------------------------
    def _poll_loop(self) -> None:
        """Follow the clients at 10 Hz; while any topic has one, poll at max_rate_hz.
        An unwatched view sleeps."""
        period = 1.0 / self.max_rate_hz
        next_follow = next_poll = time.monotonic()
        while self._running.is_set():
            now = time.monotonic()
            try:
                if now >= next_follow:
                    next_follow = now + 0.1
                    with self._lock:
                        self.follow_clients()
                if self.taps:
                    with self._lock:
                        self.poll()
                    next_poll = max(next_poll + period, now)
                else:
                    next_poll = next_follow
            except Exception as exc:  # the view goes on; the reason is in the log
                self.get_logger().error(f"poll failed: {exc!r}", throttle_duration_sec=5.0)
            time.sleep(max(0.0, min(next_poll, next_follow) - time.monotonic()))

    def follow_clients(self) -> None:
        """Open and close DDS subscriptions as clients subscribe and leave."""
        wanted = [t for t, ch in self.channels.items() if ch.has_sinks()]
        to_open, to_close = view.reconcile(wanted, self.taps)
        for topic in to_close:
            self._close_tap(topic)
        for topic in to_open:
            self._open_tap(topic)

    def poll(self) -> None:
        """Forward what the taps hold."""
        for topic, (sub, tap) in self.taps.items():
            channel = self.channels[topic]
            for data in tap.poll(lambda s=sub: take(s)):
                channel.log(data, log_time=self.sim_clock.log_time(tap.plan, data))
        if self.sim_clock.latest_ns != self._sent_time and self.taps:
            self._sent_time = self.sim_clock.latest_ns
            self.server.broadcast_time(self._sent_time)
        self._status()

    def _open_tap(self, topic: str) -> None:
        plan = self.plans[topic]
        if intra_process.local_publishers(topic):
            # composed with the stage: take its messages in-process, so that its
            # publisher sends nothing on DDS for the view (a matched DDS publish costs the
            # 5 kHz loop tens of microseconds a sample)
            local = LocalTap(plan.stream, self.event_depth)
            intra_process.add_local_subscriber(topic, local.receive)
            self.taps[topic] = (local, view.Tap(plan))
            self.get_logger().info(f"a client subscribed to {topic}: taken in-process")
            return
        known = DEFAULT_TOPICS.get(topic)
        qos = stream_qos() if plan.stream else event_qos(
            self.event_depth, known is not None and known.durability == "transient_local")
        sub = self._taps_node.create_subscription(
            message_class(plan.type), topic, lambda _m: None, qos, raw=True)
        self.taps[topic] = (sub, view.Tap(plan))
        self.get_logger().info(f"a client subscribed to {topic}: DDS subscription opened")

    def _close_tap(self, topic: str) -> None:
        entry = self.taps.pop(topic, None)
        if isinstance(entry and entry[0], LocalTap):
            intra_process.remove_local_subscriber(topic, entry[0].receive)
            self.get_logger().info(f"no client on {topic}: in-process tap closed")
        elif entry is not None:
            self._taps_node.destroy_subscription(entry[0])
            self.get_logger().info(f"no client on {topic}: DDS subscription closed")

    def _status(self) -> None:
        period = self._status_period
        now = time.monotonic()
        if period <= 0 or now - self._last_status < period:
            return
        rates = self._meter.rates({t: tap for t, (_s, tap) in self.taps.items()},
                                  now - self._last_status)
        self._last_status = now
        if rates:
            self.get_logger().info("forwarded msg/s: " + ", ".join(
                f"{t} {r:.0f}" for t, r in sorted(rates.items())))

    def _graph_nodes(self) -> list[str]:
        return [ns.rstrip("/") + "/" + n for n, ns in self.get_node_names_and_namespaces()
                if not n.startswith("_") and n != self.get_name()]

    def close(self) -> None:
        """Stop the poll thread and the server; idempotent (main() and destroy_node,
        which a composing process calls, both do)."""
        if self._closed:
            return
        self._closed = True
        self._running.clear()
        self._poller.join(timeout=5.0)
        for topic in list(self.taps):
            self._close_tap(topic)
        self.server.stop()
        self.calls.close()
        self._taps_node.destroy_node()

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


class ServeError(RuntimeError):
    """The WebSocket server could not start (address in use, bad host)."""


class _Listener(ServerListener):
    """Foxglove parameter requests -> the node (the SDK calls these on its threads); the
    protocol's other callbacks keep ServerListener's defaults (subscriptions are read
    from Channel.has_sinks in the poll)."""

    def __init__(self, node: FoxgloveViewNode) -> None:
        self.node = node

    def on_get_parameters(self, client: Any, param_names: list[str],
                          request_id: str | None = None) -> list[Parameter]:
        try:
            return self.node.calls.get_parameters(list(param_names))
        except Exception as exc:  # never let a client's request take the server down
            self.node.get_logger().warning(f"get parameters failed: {exc}")
            return []

    def on_set_parameters(self, client: Any, parameters: list[Parameter],
                          request_id: str | None = None) -> list[Parameter]:
        try:
            return self.node.calls.set_parameters(list(parameters))
        except Exception as exc:
            self.node.get_logger().warning(f"set parameters failed: {exc}")
            return []


def main(argv: list[str] | None = None) -> int:
    import os

    transport = udp_only_transport(os.environ)  # before rclpy.init makes the participant

    def make() -> FoxgloveViewNode:
        node = FoxgloveViewNode()
        node.get_logger().info(f"DDS: {transport}")
        return node

    try:
        return run_node(make, SingleThreadedExecutor, argv)
    except ServeError as exc:
        print(f"foxglove_view: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
