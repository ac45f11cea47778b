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
        self.name = name
        self._open()
        self.retries = 0
        """Requests sent again because an answer did not come (see `is_idempotent`)."""
        self.renewals = 0
        """Participants replaced after a call got no answer (`renew`)."""

    def _open(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain)
        self.node = rclpy.create_node(self.name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def renew(self) -> None:
        """Go on from a new participant. Called when a reply did not come: in the lost-path
        mode (docs/faults.md) a participant that lost one reply lost every later one too
        (seen in a fresh clone: nine tests' calls in a row, each answered in the
        server's log), so keeping it would fail every call after the first. Subscriptions
        made with `subscribe` are not carried over."""
        self.close()
        self._open()
        self.renewals += 1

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
        lost = False
        first = self.node.create_client(srv_type, name)
        spare: GraphClient | None = None
        done_at = None
        try:
            if not first.wait_for_service(timeout_sec=30.0):
                raise TimeoutError(f"service {name} not available")
            futures = [first.call_async(request)]
            requests, asked = 1, time.monotonic()
            while True:
                for i, f in enumerate(futures):
                    if f.done():
                        self.retries += requests - 1
                        lost = i > 0  # only a spare participant heard the answer
                        return f.result()
                if not self.context.ok():  # SIGINT shut the context down
                    raise KeyboardInterrupt
                now = time.monotonic()
                if now > deadline:
                    lost = True
                    raise TimeoutError(f"{name} gave no answer in {timeout_s} s"
                                       f" ({requests} requests)")
                if done_at is not None and now > done_at + grace_s:
                    lost = True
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
            if lost:
                self.renew()

    def subscribe(self, msg_type, topic: str, callback, depth: int = 100) -> None:
        """Callbacks run while call() waits (e.g. the tuner's progress)."""
        self.node.create_subscription(msg_type, topic, callback, depth)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


class Listener:
    """Subscriptions held on a participant of their own and made again on a new one when
    none of them has heard anything for `silence_s` of wall time: the lost-path mode of
    docs/faults.md, where a participant hears nothing from a running graph while a new
    one does (the soak once waited for /clock without end, a fault test 60 s for
    stage/timing). After `tries` renewals, silence raises TimeoutError: the publisher
    itself has stopped. For slow periodic topics (the stage's /clock, stage/timing); a
    renewal can lose what was sent meanwhile, so not for streams that must be complete.

    subscriptions: (message type, topic, callback, depth) each."""

    def __init__(self, domain: int, subscriptions: list[tuple[type, str, Callable, int]],
                 silence_s: float = 15.0, tries: int = 3, name: str = "graph_listener",
                 log: Callable[[str], None] | None = None) -> None:
        self.domain, self.silence_s, self.tries, self.name = domain, silence_s, tries, name
        self._subscriptions = list(subscriptions)
        self._log = log
        self.renewals = 0
        """New participants made because the one before heard nothing."""
        self.client = GraphClient(self.domain, self.name)
        self._subscribe()

    def _subscribe(self) -> None:
        for msg_type, topic, callback, depth in self._subscriptions:
            self.client.subscribe(msg_type, topic, self._heard(callback), depth)
        self.heard_wall = time.monotonic()

    def _heard(self, callback: Callable) -> Callable:
        def on_message(msg) -> None:
            self.heard_wall = time.monotonic()
            callback(msg)
        return on_message

    def poll(self, timeout_s: float = 0.0) -> None:
        """Serve one waiting message (waiting up to timeout_s); renew if silent."""
        self.client.executor.spin_once(timeout_sec=timeout_s)
        if time.monotonic() - self.heard_wall <= self.silence_s:
            return
        topics = ", ".join(t for _, t, _, _ in self._subscriptions)
        if self.renewals >= self.tries:
            raise TimeoutError(f"nothing on {topics} for {self.silence_s:g} s on each "
                               f"of {self.renewals + 1} participants")
        self.renewals += 1
        if self._log is not None:
            self._log(f"nothing on {topics} for over {self.silence_s:g} s; listening from a "
                      "new participant")
        self.client.renew()
        self._subscribe()

    def close(self) -> None:
        self.client.close()
