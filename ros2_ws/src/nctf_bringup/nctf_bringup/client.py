"""A service client for scripts and tests: its own rclpy context on the graph's domain."""

from __future__ import annotations

import os
import time
from collections.abc import Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

IDEMPOTENT = frozenset({
    "controller/set_mode", "controller/load_nct", "controller/get_run",
    "stage/reset", "stage/release", "stage/set_friction",
})
"""Services whose request may be sent twice with the same effect as once: `call` asks
them again when no answer comes within `retry_s`. A DDS service response is sometimes
lost on this 2-core machine (the server logged the request, the client never saw the
reply), and a user's or a test's call should not hang on that. Experiments (tuner/*) and
runs (controller/start_run, which has its own run id for this) are not in the set."""


class GraphClient:
    """Calls services of a running graph with deadlines, from the test process."""

    def __init__(self, domain: int) -> None:
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("graph_test_client", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.retries = 0
        """Requests sent again because an answer did not come (see IDEMPOTENT)."""

    def call(self, srv_type, name: str, request, timeout_s: float = 300.0,
             poll: Callable[[], bool] | None = None, grace_s: float = 10.0,
             retry_s: float = 10.0):
        """The service's response, or None if `poll()` (called twice a second while
        waiting) said the work is done and no response came within `grace_s` after.

        The poll is for long calls: under heavy load a DDS service response can be lost,
        and a caller that can see the result by other means (a file) should not hang.
        A service in IDEMPOTENT is asked again every `retry_s` without an answer, each
        time from a new client: the lost replies seen so far were to requests the server
        had handled (its log shows each one), so the reply path of that one client is
        suspect (not traced inside Fast DDS); a new client is discovered afresh.
        """
        deadline = time.monotonic() + timeout_s
        retry = name.lstrip("/") in IDEMPOTENT
        requests, done_at = 0, None
        while True:
            client = self.node.create_client(srv_type, name)
            try:
                if not client.wait_for_service(timeout_sec=30.0):
                    raise TimeoutError(f"service {name} not available")
                future = client.call_async(request)
                requests += 1
                asked = time.monotonic()
                while not future.done():
                    if not self.context.ok():  # SIGINT shut the context down
                        raise KeyboardInterrupt
                    now = time.monotonic()
                    if now > deadline:
                        raise TimeoutError(f"{name} gave no answer in {timeout_s} s"
                                           f" ({requests} requests)")
                    if done_at is not None and now > done_at + grace_s:
                        return None
                    if retry and now > asked + retry_s:
                        break
                    self.executor.spin_once(timeout_sec=0.5 if poll else 1.0)
                    if poll is not None and done_at is None and poll():
                        done_at = time.monotonic()
                if future.done():
                    self.retries += requests - 1
                    return future.result()
                client.remove_pending_request(future)
            finally:
                self.node.destroy_client(client)

    def subscribe(self, msg_type, topic: str, callback, depth: int = 100) -> None:
        """Callbacks run while call() waits (e.g. the tuner's progress)."""
        self.node.create_subscription(msg_type, topic, callback, depth)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
