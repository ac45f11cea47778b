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
limiting are nctf_bringup.view, which topics and services are offered view_channels, the
forwarding and its poll thread view_forwarder, the taps view_taps, the process set-up
view_process.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

import foxglove
import rclpy
from foxglove.websocket import Capability
from nctf_common import intra_process
from nctf_common.node_main import run_node, start_or_destroy
from nctf_common.parameters import declare_parameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from . import view
from .view_calls import GraphCalls, ParameterListener
from .view_channels import (
    ServiceOffers,
    TopicChannels,
    listing,
    sdk_channel,
    sdk_service,
)
from .view_forwarder import Forwarder
from .view_process import idle_priority, udp_only_transport
from .view_taps import TapSource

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
    """Wiring only: graph listing -> channels and services (view_channels); client
    subscriptions -> taps, polled into Channel.log by a thread (view_forwarder); Foxglove
    service calls and parameters -> graph calls (view_calls)."""

    def __init__(self) -> None:
        super().__init__("foxglove_view")
        self._parts: list[Callable[[], None]] = []  # how to stop what is up, newest first
        start_or_destroy(self, self._start)

    def _start(self) -> None:
        p = declare_parameters(self, _PARAMS)
        max_rate_hz = float(p["max_rate_hz"])
        if max_rate_hz <= 0:
            raise ValueError(f"max_rate_hz = {max_rate_hz} must be > 0")
        log = self.get_logger()
        self.calls = GraphCalls(self.context.get_domain_id(), log, self._graph_nodes,
                                float(p["service_timeout_s"]))
        self._parts.append(self.calls.close)
        caps = [Capability.Time]
        if p["services"]:
            caps.append(Capability.Services)
        if p["parameters"]:
            caps.append(Capability.Parameters)
        try:
            self.server = foxglove.start_server(
                name="nctf_stage", host=str(p["host"]), port=int(p["port"]),
                capabilities=caps, supported_encodings=["cdr"],
                server_listener=ParameterListener(self.calls, log),
                message_backlog_size=int(p["message_backlog"]))
        except Exception as exc:  # the SDK raises its own error types
            raise ServeError(f"cannot serve on {p['host']}:{p['port']}: {exc}") from exc
        self._parts.append(self.server.stop)
        log.info(f"Foxglove WebSocket server on ws://{p['host']}:{self.server.port} "
                 f"(max_rate_hz {max_rate_hz:g} per stream topic)")
        # The taps' subscriptions live on a node nobody spins (view_taps.TapSource).
        self._taps_node = rclpy.create_node(
            "_foxglove_view_taps", context=self.context, use_global_arguments=False,
            start_parameter_services=False)
        self._parts.append(self._taps_node.destroy_node)
        channels = TopicChannels(log, sdk_channel,
                                 streams=[t for t in p["stream_topics"] if t],
                                 exclude=[t for t in p["exclude_topics"] if t])
        self.forwarder = Forwarder(
            channels, TapSource(self._taps_node, int(p["event_depth"]), log), log,
            self.server.broadcast_time, max_rate_hz=max_rate_hz,
            status_period_s=float(p["status_period_s"]))
        self.offers = ServiceOffers(
            log, self.count_services,
            lambda *spec: sdk_service(*spec, call=self.calls.call), self.server.add_services)
        self.discover()
        # The executor keeps discovery and the parameter services; the taps have the
        # forwarder's thread.
        self.create_timer(float(p["discovery_period_s"]), self.discover)
        self.forwarder.start()
        self._parts.append(self.forwarder.stop)
        if p["idle_priority"] and intra_process.enabled():
            # every thread of the stage process, its 5 kHz loop among them, would go idle
            log.info("composed with the stage: idle_priority not applied")
        elif p["idle_priority"]:
            log.info(f"{idle_priority()} threads at idle priority (SCHED_IDLE)")

    def discover(self) -> None:
        """List the graph's topics and services; what changed is advertised or offered."""
        self.forwarder.advertise(listing(self.get_topic_names_and_types()))
        if self.get_parameter("services").value:
            self.offers.update(listing(self.get_service_names_and_types()))

    def _graph_nodes(self) -> list[str]:
        return [ns.rstrip("/") + "/" + n for n, ns in self.get_node_names_and_namespaces()
                if not n.startswith("_") and n != self.get_name()]

    def close(self) -> None:
        """Stop the poll thread, the taps and the server, whatever of them is up (a
        refused start stops the part it got to); idempotent (main() and destroy_node,
        which a composing process calls, both do)."""
        while self._parts:
            self._parts.pop()()

    def destroy_node(self) -> None:
        self.close()
        super().destroy_node()


class ServeError(RuntimeError):
    """The WebSocket server could not start (address in use, bad host)."""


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
