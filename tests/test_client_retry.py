"""GraphClient asks an idempotent service again while no answer comes, and only then.

A server in this process (its own context, on a private domain) answers the first
request of each service only after 6 s, as a reply that is slow or lost, and the later
ones at once (a multithreaded executor with a reentrant group, so they do not queue
behind the first). A reply cannot be dropped on purpose from rclpy's side; holding it
back stands in for that.
"""

from __future__ import annotations

import threading
import time

import pytest
from graph_helpers import own_context_node
from nctf_bringup.client import GraphClient
from nctf_controller.ros_stage import RosStage, StageError
from nctf_controller.services import is_idempotent
from nctf_msgs.srv import RunStep, SetControllerMode
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor

SLOW_S = 6.0


@pytest.fixture()
def lossy_server():
    """Serves controller/set_mode and tuner/run_step; the first answer of each is slow."""
    with own_context_node("lossy_server") as (domain, node):
        seen: dict[str, int] = {}
        answered: list[int] = []

        def lossy(name: str):
            def serve(_req, res):
                seen[name] = seen.get(name, 0) + 1
                n = seen[name]
                if n == 1:
                    time.sleep(SLOW_S)
                res.success, res.message = True, f"answer to request {n}"
                answered.append(n)
                return res
            return serve

        group = ReentrantCallbackGroup()
        node.create_service(SetControllerMode, "controller/set_mode", lossy("set_mode"),
                            callback_group=group)
        node.create_service(RunStep, "tuner/run_step", lossy("run_step"),
                            callback_group=group)
        executor = MultiThreadedExecutor(num_threads=4, context=node.context)
        executor.add_node(node)
        spin = threading.Thread(target=lambda: executor.spin(), daemon=True)
        spin.start()
        try:
            yield domain, seen
        finally:
            end = time.monotonic() + SLOW_S + 5  # let the held-back answers go out first
            while len(answered) < sum(seen.values()) and time.monotonic() < end:
                time.sleep(0.1)
            executor.shutdown()
            spin.join(timeout=10)


def test_idempotent_service_is_asked_again_and_the_first_answer_is_the_result(
        lossy_server):
    domain, seen = lossy_server
    client = GraphClient(domain)
    try:
        t0 = time.monotonic()
        res = client.call(SetControllerMode, "controller/set_mode",
                          SetControllerMode.Request(mode="idle"), timeout_s=30.0, retry_s=0.5)
        # asked again from a new participant while the first is held back: the answer
        # is a later request's, long before the first one's would have come
        assert int(res.message.split()[-1]) >= 2, res.message
        assert client.retries >= 1 and seen["set_mode"] >= 2
        assert time.monotonic() - t0 < SLOW_S, "the held-back first answer was awaited"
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


def test_a_call_left_unanswered_moves_the_client_to_a_new_participant(lossy_server):
    """An experiment is not asked twice, so its lost reply is a timeout; the client then
    goes on from a new participant (a deaf one lost every later reply too) and the next
    call is answered there."""
    domain, seen = lossy_server
    client = GraphClient(domain)
    try:
        old = client.node
        with pytest.raises(TimeoutError, match="gave no answer in 1.0 s"):
            client.call(RunStep, "tuner/run_step", RunStep.Request(), timeout_s=1.0)
        assert client.renewals == 1 and client.node is not old
        res = client.call(RunStep, "tuner/run_step", RunStep.Request(), timeout_s=30.0)
        assert res.message == "answer to request 2" and client.renewals == 1
        # an idempotent call answered only through a spare participant: renewed as well
        res = client.call(SetControllerMode, "controller/set_mode",
                          SetControllerMode.Request(mode="idle"), timeout_s=30.0, retry_s=0.5)
        assert int(res.message.split()[-1]) >= 2 and client.renewals == 2
    finally:
        client.close()


def test_the_tuners_stage_asks_the_same_services_again_from_its_own_node(lossy_server):
    """RosStage (the tuner's calls) retries by the same list: set_mode is asked again and
    answered by the second request; an experiment times out after one request."""
    domain, seen = lossy_server
    client = GraphClient(domain, "tuner_like")
    spin = threading.Thread(target=lambda: client.executor.spin(), daemon=True)
    spin.start()
    try:
        stage = RosStage(client.node, service_timeout_s=1.0)
        set_mode = client.node.create_client(SetControllerMode, "controller/set_mode")
        res = stage._call(set_mode, SetControllerMode.Request(mode="idle"))
        assert res.message == "answer to request 2"
        run_step = client.node.create_client(RunStep, "tuner/run_step")
        with pytest.raises(StageError, match="did not answer within 1.0 s"):
            stage._call(run_step, RunStep.Request())
        assert seen["run_step"] == 1
        with pytest.raises(StageError, match=r"service /stage/reset is not available "
                           r"within 1.0 s: simulator not up"):
            stage.move_to_rest(1e-3)
    finally:
        client.executor.shutdown()
        spin.join(timeout=10)
        client.close()


@pytest.mark.parametrize(("name", "retried"), [
    ("controller/set_mode", True), ("/controller/get_run", True),
    ("/stage_a/stage/reset", True), ("controller/start_run", True),
    ("tuner/run_step", False), ("recorder/start", False), ("stage/reset_all", False),
    ("mystage/reset", False),
])
def test_idempotent_names_match_under_a_namespace_and_only_whole_names(name, retried):
    assert is_idempotent(name) is retried


@pytest.mark.parametrize(("name", "bag_path", "retried"), [
    ("recorder/start", "/tmp/bags/run1", True), ("/ns/recorder/start", "/tmp/b", True),
    ("recorder/start", "", False),  # a repeat would open a second, auto-named bag
    ("recorder/stop", "/tmp/b", True),
    ("recorder/stop", "", False),  # a repeat would answer "not recording"
])
def test_recorder_start_and_stop_are_retried_only_when_they_name_their_bag(
        name, bag_path, retried):
    from nctf_msgs.srv import StartRecording, StopRecording

    srv = StartRecording if name.endswith("start") else StopRecording
    assert is_idempotent(name, srv.Request(bag_path=bag_path)) is retried
    assert is_idempotent(name) is False  # without the request: never
