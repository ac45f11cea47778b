"""A service client for scripts, tests and the CLI: its own rclpy context on the graph's domain."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import rclpy
from nctf_controller.services import is_idempotent
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor


class GraphClient:
    """Calls services of a running graph with deadlines, from a test, a script or the CLI."""

    def __init__(self, domain: int, name: str = "graph_test_client") -> None:
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.domain = domain
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.retries = 0
        """Requests sent again because an answer did not come (see `is_idempotent`)."""

    def call(self, srv_type, name: str, request, timeout_s: float = 300.0,
             poll: Callable[[], bool] | None = None, grace_s: float = 10.0,
             retry_s: float = 10.0):
        """The service's response, or None if `poll()` (called twice a second while
        waiting) said the work is done and no response came within `grace_s` after.

        The poll is for long calls: under heavy load a DDS service response can be lost,
        and a caller that can see the result by other means (a file) should not hang.
        An idempotent service (nctf_controller.services) is asked again every `retry_s`
        without an answer, each time from a new participant (its own context), while the
        first request stays pending: in the lost replies seen so far the server had handled
        every request, and 30 new clients of one participant got no reply either, so what
        failed was that participant's path from the server (not traced inside Fast DDS).
        """
        deadline = time.monotonic() + timeout_s
        retry = is_idempotent(name, request)
        first = self.node.create_client(srv_type, name)
        spare: GraphClient | None = None
        done_at = None
        try:
            if not first.wait_for_service(timeout_sec=30.0):
                raise TimeoutError(f"service {name} not available")
            futures = [first.call_async(request)]
            requests, asked = 1, time.monotonic()
            while True:
                for f in futures:
                    if f.done():
                        self.retries += requests - 1
                        return f.result()
                if not self.context.ok():  # SIGINT shut the context down
                    raise KeyboardInterrupt
                now = time.monotonic()
                if now > deadline:
                    raise TimeoutError(f"{name} gave no answer in {timeout_s} s"
                                       f" ({requests} requests)")
                if done_at is not None and now > done_at + grace_s:
                    return None
                if retry and now > asked + retry_s:
                    if spare is not None:
                        spare.close()
                        futures = futures[:1]
                    spare = GraphClient(self.domain, f"{self.node.get_name()}_retry")
                    cli = spare.node.create_client(srv_type, name)
                    if cli.wait_for_service(timeout_sec=max(0.1, min(30.0, deadline - now))):
                        futures.append(cli.call_async(request))
                        requests += 1
                    asked = time.monotonic()
                wait_s = 0.5 if poll else 1.0
                if spare is not None:
                    wait_s = 0.1
                    spare.executor.spin_once(timeout_sec=wait_s)
                self.executor.spin_once(timeout_sec=wait_s)
                if poll is not None and done_at is None and poll():
                    done_at = time.monotonic()
        finally:
            self.node.destroy_client(first)
            if spare is not None:
                spare.close()

    def subscribe(self, msg_type, topic: str, callback, depth: int = 100) -> None:
        """Callbacks run while call() waits (e.g. the tuner's progress)."""
        self.node.create_subscription(msg_type, topic, callback, depth)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
