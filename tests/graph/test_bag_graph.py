"""Recorder and replay nodes in a real DDS graph.

A separate publisher process (nctf_bringup.synthetic_graph, the graph's topics at 5 kHz, a
marked step run) calls recorder/start and recorder/stop around its run, as the tuner
does; every message it published must be in the bag. Replay of that bag into a second
recorder must reproduce the /stage/state stream byte for byte, in order.
Each test holds its own ROS_DOMAIN_ID, discovers on localhost only, waits on conditions
(subscriber matching, service availability) with deadlines, and stops its processes
by PID.
"""

from __future__ import annotations

import json
import subprocess

import pytest
from graph_helpers import REPO_INSTALL, RosProcess, python_exe
from nctf_bringup.bag.extract import experiment_table
from nctf_bringup.bag.reader import BagReader

pytestmark = pytest.mark.slow

PUBLISHER = ["-m", "nctf_bringup.synthetic_graph"]  # the installed one, as graph_env has it
LIB = REPO_INSTALL / "nctf_bringup" / "lib" / "nctf_bringup"
SAMPLES = 25000  # 5 s of stage time at 5 kHz: ~105k messages


def run_publisher(args: list[str], env: dict, timeout: float) -> dict:
    out = subprocess.run(
        ["timeout", "-s", "KILL", str(int(timeout) + 5), python_exe(), *PUBLISHER,
         *args, "--timeout", str(timeout)],
        env=env, capture_output=True, text=True, timeout=timeout + 10,
        start_new_session=True, stdin=subprocess.DEVNULL)
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def recorded(graph_env, tmp_path_factory):
    base = tmp_path_factory.mktemp("rec")
    bag = base / "run5k"
    with RosProcess([str(LIB / "recorder_node")], graph_env, base / "recorder.log",
                    deadline_s=150) as rec:
        report = run_publisher(["--samples", str(SAMPLES), "--rate", "5000",
                                "--record", str(bag)], graph_env, timeout=120)
        assert report["stop"]["success"], (report, rec.output())
    return bag, report


def test_recorder_loses_no_message_at_5khz_from_a_separate_publisher(recorded):
    bag_path, report = recorded
    bag = BagReader(bag_path)
    assert bag.complete, bag.problems
    recorded_counts = {n: t.message_count for n, t in bag.topics.items()
                       if n in report["published"]}
    assert recorded_counts == report["published"]  # zero loss on every topic
    assert report["stop"]["message_count"] == sum(report["published"].values())
    idx = [bag.decode(m).sample_index for m in bag.messages(["/stage/state"])]
    assert idx == list(range(report["first_index"], report["last_index"] + 1))
    custom = bag.metadata["custom_data"]
    assert int(custom["received./stage/state"]) == SAMPLES
    print(f"published rate {report['rate_achieved_hz']:.0f} samples/s, "
          f"{sum(report['published'].values())} messages, lost 0")


def test_bag_metrics_equal_the_live_metrics_of_the_same_run(recorded):
    bag_path, report = recorded
    rows = experiment_table(BagReader(bag_path))
    assert len(rows) == 1 and rows[0]["experiment"] == "step"
    assert rows[0]["metrics"] == report["live_step"]
    assert rows[0]["mismatch"] == []


def test_replay_reproduces_the_recorded_stage_state_stream(recorded, graph_env, tmp_path):
    bag_path, _report = recorded
    copy = tmp_path / "replayed"
    with RosProcess([str(LIB / "recorder_node"), "--ros-args", "-p", f"bag_path:={copy}"],
                    graph_env, tmp_path / "recorder.log", deadline_s=150) as rec:
        play = subprocess.run(
            ["timeout", "-s", "KILL", "100", str(LIB / "replay_node"), "--ros-args",
             "-p", f"bag:={bag_path}", "-p", "rate:=0.0", "-p", "wait_subscribers:=1",
             "-p", "topics:=[/stage/state, /experiment_markers]"],
            env=graph_env, capture_output=True, text=True, timeout=110,
            start_new_session=True, stdin=subprocess.DEVNULL)
        assert play.returncode == 0, play.stderr[-3000:]
        stop = run_publisher(["--stop-only"], graph_env, timeout=60)["stop"]
        assert stop["success"], (stop, rec.output())
    original = [m.data for m in BagReader(bag_path).messages(["/stage/state"])]
    replayed = [m.data for m in BagReader(copy).messages(["/stage/state"])]
    assert len(replayed) == len(original) == SAMPLES
    assert replayed == original


def test_start_keeps_the_message_that_showed_a_stream_flowing(graph_env, tmp_path):
    # A publisher that is in the graph but sends its first message only while the start
    # waits for it (a replay, a stage started with the recorder): that first message is
    # the one the wait takes to see the stream flowing, and it must be in the bag, the
    # stream unbroken after it (a dropped one cost a replay its first of 25000).
    import time

    from nctf_bringup.client import GraphClient
    from nctf_msgs.msg import StageState
    from nctf_msgs.srv import StartRecording, StopRecording

    client = GraphClient(int(graph_env["ROS_DOMAIN_ID"]))
    try:
        with RosProcess([str(LIB / "recorder_node")], graph_env, tmp_path / "recorder.log",
                        deadline_s=100) as rec:
            state = client.node.create_publisher(StageState, "stage/state", 1000)
            end = time.monotonic() + 30
            while state.get_subscription_count() < 1 and time.monotonic() < end:
                client.executor.spin_once(timeout_sec=0.05)
            assert state.get_subscription_count() == 1, rec.output()
            sent: list[int] = []
            first_at = time.monotonic() + 1.0  # after the start request has gone out

            def send() -> None:
                if time.monotonic() >= first_at and len(sent) < 50:
                    state.publish(StageState(sample_index=len(sent)))
                    sent.append(len(sent))

            client.node.create_timer(0.01, send)
            res = client.call(StartRecording, "recorder/start",
                              StartRecording.Request(bag_path=str(tmp_path / "bag")), 60)
            assert res.success and "waited" in res.message, res.message
            end = time.monotonic() + 30
            while len(sent) < 50 and time.monotonic() < end:
                client.executor.spin_once(timeout_sec=0.05)
            assert client.call(StopRecording, "recorder/stop", StopRecording.Request(),
                               60).success
    finally:
        client.close()
    bag = BagReader(tmp_path / "bag")
    assert [bag.decode(m).sample_index for m in bag.messages(["/stage/state"])] == sent


def test_repeated_named_start_and_stop_succeed_and_others_are_refused(graph_env, tmp_path):
    # A client that sends the same start again (the same bag_path) must get
    # success and the same bag, the recording going on untouched (one bag, every message
    # from its start to the stop in it); a start naming another bag, or none, while
    # recording is still refused, and the recorder goes on serving. The same for a stop
    # naming the bag it closed: a repeat gets the first answer again.
    import time

    from nctf_bringup.client import GraphClient
    from nctf_msgs.msg import StageState
    from nctf_msgs.srv import StartRecording, StopRecording

    bag_a, bag_b = tmp_path / "a", tmp_path / "b"
    client = GraphClient(int(graph_env["ROS_DOMAIN_ID"]))
    try:
        with RosProcess([str(LIB / "recorder_node")], graph_env, tmp_path / "recorder.log",
                        deadline_s=100) as rec:
            state = client.node.create_publisher(StageState, "stage/state", 1000)
            sent: list[int] = []

            def send() -> None:
                state.publish(StageState(sample_index=len(sent)))
                sent.append(len(sent))

            end = time.monotonic() + 30
            while state.get_subscription_count() < 1 and time.monotonic() < end:
                client.executor.spin_once(timeout_sec=0.05)
            assert state.get_subscription_count() == 1, rec.output()
            timer = client.node.create_timer(0.01, send)  # sending, so the start can see it

            def start(path) -> StartRecording.Response:
                return client.call(StartRecording, "recorder/start",
                                   StartRecording.Request(bag_path=str(path)), 60)

            first = start(bag_a)
            assert first.success and first.bag_path == str(bag_a), first.message
            again = start(bag_a)
            assert again.success and again.bag_path == str(bag_a), again.message
            assert "already" in again.message, again.message
            other = start(bag_b)
            assert not other.success and str(bag_a) in other.message, other.message
            unnamed = start("")
            assert not unnamed.success and str(bag_a) in unnamed.message, unnamed.message
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                client.executor.spin_once(timeout_sec=0.02)
            timer.cancel()  # no more sends: the stop drains the rest

            def stop(path) -> StopRecording.Response:
                return client.call(StopRecording, "recorder/stop",
                                   StopRecording.Request(bag_path=str(path)), 60)

            assert not stop(bag_b).success  # not the open bag: refused, still recording
            closed = stop(bag_a)
            assert closed.success and closed.bag_path == str(bag_a), closed.message
            # the same stop again: the same answer
            repeat = stop(bag_a)
            assert repeat.success and "already" in repeat.message, repeat.message
            assert (repeat.bag_path, repeat.message_count) == (
                str(bag_a), closed.message_count)
            unnamed = stop("")
            assert not unnamed.success and unnamed.message == "not recording"
    finally:
        client.close()
    assert not bag_b.exists()
    bag = BagReader(bag_a)
    got = [bag.decode(m).sample_index for m in bag.messages(["/stage/state"])]
    assert len(got) > 50 and got == list(range(got[0], sent[-1] + 1)), (got[:3], sent[-1])


def test_start_waits_for_every_publisher_and_names_the_ones_not_sending(graph_env, tmp_path):
    # Three publishers in the graph: /stage/state sending every 10 ms (it must count as
    # reaching the recorder), a silent /stage/truth (a per-sample stream with nothing
    # from it yet) and a best-effort /reference, which can never match the recorder's
    # reliable subscription. The start must wait, give up after match_timeout_s, and name
    # the last two with the reason.
    import time

    from nctf_bringup.client import GraphClient
    from nctf_msgs.msg import PositionReference, StageState, StageTruth
    from nctf_msgs.srv import StartRecording, StopRecording
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    client = GraphClient(int(graph_env["ROS_DOMAIN_ID"]))
    try:
        with RosProcess([str(LIB / "recorder_node"), "--ros-args", "-p",
                         "match_timeout_s:=2.0"], graph_env, tmp_path / "recorder.log",
                        deadline_s=100) as rec:
            client.node.create_publisher(PositionReference, "reference", QoSProfile(
                depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
            client.node.create_publisher(StageTruth, "stage/truth", 10)
            state = client.node.create_publisher(StageState, "stage/state", 10)
            client.node.create_timer(0.01, lambda: state.publish(StageState()))
            end = time.monotonic() + 30
            while state.get_subscription_count() < 1 and time.monotonic() < end:
                client.executor.spin_once(timeout_sec=0.05)
            assert state.get_subscription_count() == 1, rec.output()
            res = client.call(StartRecording, "recorder/start",
                              StartRecording.Request(bag_path=str(tmp_path / "bag")), 60)
            assert res.success, res.message
            late = res.message.split("not yet receiving from every publisher: ")[-1]
            assert late == "/stage/truth (no message yet), /reference (matched 0 of 1)", \
                res.message
            assert "waited 2." in res.message, res.message
            assert client.call(StopRecording, "recorder/stop", StopRecording.Request(),
                               60).success
    finally:
        client.close()
