"""The Foxglove view's core (nctf_bringup.view): which topics become channels, which DDS
subscriptions follow the clients, what a poll forwards, and the sim-time log times;
plus the service schemas it offers and the layout file's message paths."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

from nctf_bringup import view
from nctf_bringup.bag import schemas
from rclpy.serialization import serialize_message

REPO = Path(__file__).resolve().parents[2]
LAYOUT = REPO / "ros2_ws" / "src" / "nctf_bringup" / "config" / "foxglove" / \
    "nctf_stage_layout.json"


def test_every_graph_topic_becomes_a_channel_with_the_recorders_schema():
    topics = [("/stage/state", ["nctf_msgs/msg/StageState"]),
              ("/tuner/progress", ["nctf_msgs/msg/Progress"]),
              ("/clock", ["rosgraph_msgs/msg/Clock"]),
              ("/parameter_events", ["rcl_interfaces/msg/ParameterEvent"]),
              ("/twice", ["nctf_msgs/msg/StageState", "nctf_msgs/msg/StageTruth"]),
              ("/nowhere", ["nowhere_msgs/msg/Nothing"])]
    plans, skipped = view.plan_channels(topics)
    assert sorted(plans) == ["/clock", "/stage/state", "/tuner/progress"]
    state = plans["/stage/state"]
    assert state.schema == schemas.message_definition("nctf_msgs/msg/StageState")
    assert state.stream and state.sim_stamped
    assert plans["/clock"].stream
    # progress is stamped with wall time: not a sim-time log time (as in the bag)
    assert not plans["/tuner/progress"].stream and not plans["/tuner/progress"].sim_stamped
    assert skipped["/parameter_events"] == "excluded"
    assert skipped["/twice"].startswith("2 types")
    assert "nowhere_msgs/msg/Nothing.msg" in skipped["/nowhere"]


def test_a_topic_the_project_does_not_know_is_forwarded_whole_with_its_own_stamp_rule():
    plans, _ = view.plan_channels([("/my/state", ["nctf_msgs/msg/StageState"])],
                                  streams=["/stage/state"])
    assert not plans["/my/state"].stream and plans["/my/state"].sim_stamped


def test_dds_subscriptions_follow_the_clients_subscriptions():
    assert view.reconcile(["/a", "/b"], []) == (["/a", "/b"], [])
    assert view.reconcile(["/b"], ["/a", "/b"]) == ([], ["/a"])
    assert view.reconcile([], {"/a": 1}) == ([], ["/a"])


def _queue(items):
    it = iter(items)
    return lambda: next(it, None)


def test_a_stream_poll_forwards_only_the_newest_sample_and_an_event_poll_everything():
    plans, _ = view.plan_channels([("/stage/state", ["nctf_msgs/msg/StageState"]),
                                   ("/experiment_markers",
                                    ["nctf_msgs/msg/ExperimentMarker"])])
    stream = view.Tap(plans["/stage/state"])
    assert stream.poll(_queue([b"1", b"2", b"3"])) == [b"3"]
    assert stream.poll(_queue([])) == []
    assert (stream.taken, stream.forwarded) == (3, 1)
    events = view.Tap(plans["/experiment_markers"], max_batch=2)
    take = _queue([b"a", b"b", b"c"])
    assert events.poll(take) == [b"a", b"b"]  # a burst is spread over polls, not dropped
    assert events.poll(take) == [b"c"]


def test_log_times_are_sim_time_like_the_bags():
    from nctf_msgs.msg import Progress, StageState

    plans, _ = view.plan_channels([("/stage/state", ["nctf_msgs/msg/StageState"]),
                                   ("/tuner/progress", ["nctf_msgs/msg/Progress"])])
    clock = view.SimClock()
    progress = serialize_message(Progress())
    assert clock.log_time(plans["/tuner/progress"], progress) == 0  # nothing seen yet
    msg = StageState(sample_index=5)
    msg.header.stamp.sec, msg.header.stamp.nanosec = 2, 1_000
    assert clock.log_time(plans["/stage/state"], serialize_message(msg)) == 2_000_001_000
    p = Progress()
    p.header.stamp.sec = 1_800_000_000  # wall time: not taken as sim time
    assert clock.log_time(plans["/tuner/progress"], serialize_message(p)) == 2_000_001_000
    assert clock.log_time(plans["/stage/state"], b"\x00\x01") == 2_000_001_000  # too short


def test_rate_meter_reports_forwarded_messages_per_second():
    plans, _ = view.plan_channels([("/stage/state", ["nctf_msgs/msg/StageState"])])
    tap = view.Tap(plans["/stage/state"])
    meter = view.RateMeter()
    for _ in range(50):
        tap.poll(_queue([b"x"]))
    assert meter.rates({"/stage/state": tap}, 0.5) == {"/stage/state": 100.0}
    assert meter.rates({"/stage/state": tap}, 0.5) == {"/stage/state": 0.0}


def test_the_graphs_services_are_offered_with_request_and_response_schemas():
    found, skipped = view.service_plan([
        ("/tuner/run_open_loop", ["nctf_msgs/srv/RunOpenLoop"]),
        ("/stage/release", ["std_srvs/srv/Trigger"]),
        ("/ballscrew_sim/get_parameters", ["rcl_interfaces/srv/GetParameters"]),
        ("/tuner/broken", ["nctf_msgs/srv/NoSuchService"]),
    ])
    assert sorted(found) == ["/stage/release", "/tuner/run_open_loop"]
    typ, req, res = found["/tuner/run_open_loop"]
    assert typ == "nctf_msgs/srv/RunOpenLoop"
    assert [ln.split()[1] for ln in req.splitlines() if ln.split("#")[0].strip()] == [
        "current_a", "duration_s", "record_s", "load_nct"]
    assert "bool success" in res and "---" not in req + res
    assert found["/stage/release"][1] == "\n"  # Trigger's empty request
    assert "NoSuchService.srv" in skipped["/tuner/broken"]
    # rosbags reads them as the message types Foxglove encodes the call with
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(req, "nctf_msgs/srv/RunOpenLoop_Request"))
    [key] = [k for k in store.fielddefs if k.endswith("RunOpenLoop_Request")]
    assert [f[0] for f in store.fielddefs[key][1]] == [
        "current_a", "duration_s", "record_s", "load_nct"]


def _fields(type_name: str) -> dict[str, str]:
    """field name -> type of one message definition (the top-level section only)."""
    text = schemas.message_definition(type_name).split("=" * 80)[0]
    out = {}
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if line and "=" not in line.split()[1]:
            out[line.split()[1]] = line.split()[0]
    return out


def test_the_layout_is_current_and_every_path_in_it_names_a_real_field():
    run = subprocess.run([sys.executable, str(REPO / "scripts" / "make_foxglove_layout.py"),
                          "--check"], capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    layout = json.loads(LAYOUT.read_text())
    from nctf_bringup.bag.recording import DEFAULT_TOPICS

    text = json.dumps(layout["configById"])
    paths = set(re.findall(r'"(/[a-z_/]+(?:\.[a-z_]+)+)', text))
    topics = set(re.findall(r'"topicPath": "(/[a-z_/]+)"', text))
    assert {"/controller/state.position_m", "/controller/state.error_m",
            "/controller/state.nct_rate_m_s", "/controller/state.command_a"} <= paths
    # per-sample topics: only /controller/state, the one off the loop's round trip
    assert {p.split(".")[0] for p in paths} == {"/controller/state"}
    for path in paths:
        topic, field = path.split(".")[:2]
        assert field in _fields(DEFAULT_TOPICS[topic].type), path
    assert topics == {"/experiment_markers", "/tuner/progress"}
    services = {c["serviceName"]: json.loads(c["requestPayload"])
                for k, c in layout["configById"].items() if k.startswith("CallService!")}
    assert set(services) == {"/tuner/run_open_loop", "/tuner/run_step"}
    for name, payload in services.items():
        req, _ = schemas.service_definitions(
            "nctf_msgs/srv/" + "".join(w.title() for w in name.split("/")[-1].split("_")))
        fields = [ln.split()[1] for ln in req.split("=" * 80)[0].splitlines()
                  if ln.split("#")[0].strip()]
        assert list(payload) == fields, (name, fields)
