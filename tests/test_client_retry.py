"""GraphClient asks an idempotent service again while no answer comes, and only then.

A server in this process (its own context, on a private domain) answers the first
request of each service only after 2 s, as a reply that is slow or lost. (A reply cannot
be dropped from rclpy's side: an executor takes no new request from a service while one
of its callbacks is pending, so the later requests queue behind the first.)
"""

from __future__ import annotations

import threading
import time

import pytest
import rclpy
from graph_helpers import domain_id
from nctf_bringup.client import GraphClient
from nctf_msgs.srv import RunStep, SetControllerMode
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

SLOW_S = 2.0


@pytest.fixture()
def lossy_server():
    """Serves controller/set_mode and tuner/run_step; the first answer of each is slow."""
    with domain_id() as domain:
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node("lossy_server", context=ctx)
        seen: dict[str, int] = {}

        def lossy(name: str):
            def serve(_req, res):
                seen[name] = seen.get(name, 0) + 1
                n = seen[name]
                if n == 1:
                    time.sleep(SLOW_S)
                res.success, res.message = True, f"answer to request {n}"
                return res
            return serve

        node.create_service(SetControllerMode, "controller/set_mode", lossy("set_mode"))
        node.create_service(RunStep, "tuner/run_step", lossy("run_step"))
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        spin = threading.Thread(target=lambda: executor.spin(), daemon=True)
        spin.start()
        try:
            yield domain, seen
        finally:
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
            spin.join(timeout=10)


def test_idempotent_service_is_asked_again_and_the_first_answer_is_the_result(
        lossy_server):
    domain, seen = lossy_server
    client = GraphClient(domain)
    try:
        res = client.call(SetControllerMode, "controller/set_mode",
                          SetControllerMode.Request(mode="idle"), timeout_s=30.0, retry_s=0.5)
        # asked again, from a new client, while the first request is being handled;
        # the first answer after that goes to the newest client
        assert res.message.startswith("answer to request ")
        assert int(res.message.split()[-1]) >= 2
        assert 1 <= client.retries <= SLOW_S / 0.5 + 1
    finally:
        client.close()


def test_experiment_service_is_never_sent_twice(lossy_server):
    domain, seen = lossy_server
    client = GraphClient(domain)
    try:
        res = client.call(RunStep, "tuner/run_step", RunStep.Request(), timeout_s=30.0,
                          retry_s=0.5)
        assert res.message == "answer to request 1"
        assert client.retries == 0
        time.sleep(0.5)
        assert seen["run_step"] == 1
    finally:
        client.close()
