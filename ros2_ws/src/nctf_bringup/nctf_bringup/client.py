"""A service client for scripts, tests and the CLI: its own rclpy context on the graph's domain."""

from __future__ import annotations

import time

import rclpy
from nctf_common.qos import service_qos
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

SERVICE_WAIT_S = 30.0
"""How long a call waits for its service to be discovered before it says it is not there."""


class GraphClient:
    """Calls services of a running graph with deadlines, from a test, a script or the CLI.

    Each call sends its request once and waits for the answer until its deadline, as
    `ros2 service call` does: the graph answers every call (docs/faults.md, "Service
    calls", with scripts/stress_services.py), so a call without an answer is an error to
    report, not one to hide by asking again."""

    def __init__(self, domain: int, name: str = "graph_test_client") -> None:
        self.domain = domain
        self.name = name
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = rclpy.create_node(self.name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def call(self, srv_type, name: str, request, timeout_s: float = 300.0):
        """The service's response. TimeoutError when the service is not discovered within
        SERVICE_WAIT_S or the answer does not come within timeout_s; KeyboardInterrupt
        when SIGINT shut the context down meanwhile."""
        client = self.node.create_client(srv_type, name, qos_profile=service_qos())
        try:
            if not client.wait_for_service(timeout_sec=min(SERVICE_WAIT_S, timeout_s)):
                raise TimeoutError(f"service {name} not available")
            deadline = time.monotonic() + timeout_s
            future = client.call_async(request)
            while not future.done():
                if not self.context.ok():
                    raise KeyboardInterrupt
                if time.monotonic() > deadline:
                    raise TimeoutError(f"{name} gave no answer in {timeout_s:g} s")
                self.executor.spin_once(timeout_sec=0.1)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def subscribe(self, msg_type, topic: str, callback, depth: int = 100) -> None:
        """Callbacks run while call() waits (e.g. the tuner's progress) or in spin_for."""
        self.node.create_subscription(msg_type, topic, callback, depth)

    def spin_until(self, cond, timeout_s: float, what: str) -> None:
        """Serve callbacks until cond() holds; TimeoutError naming `what` after timeout_s."""
        deadline = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > deadline:
                raise TimeoutError(f"{what} not within {timeout_s:g} s")
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
