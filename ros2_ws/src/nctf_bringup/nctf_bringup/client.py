"""A service client for scripts and tests: its own rclpy context on the graph's domain."""

from __future__ import annotations

import os

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


class GraphClient:
    """Calls services of a running graph with deadlines, from the test process."""

    def __init__(self, domain: int) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("graph_test_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def call(self, srv_type, name: str, request, timeout_s: float = 300.0):
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=30.0):
                raise TimeoutError(f"service {name} not available")
            future = client.call_async(request)
            self.executor.spin_until_future_complete(future, timeout_sec=timeout_s)
            if not future.done():
                raise TimeoutError(f"{name} gave no answer in {timeout_s} s")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def subscribe(self, msg_type, topic: str, callback, depth: int = 100) -> None:
        """Callbacks run while call() waits (e.g. the tuner's progress)."""
        self.node.create_subscription(msg_type, topic, callback, depth)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
