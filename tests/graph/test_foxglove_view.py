"""The Foxglove live view in a real graph, read by a real WebSocket client.

A graph (the composed stage with foxglove_view in its process, and the tuner) on its own
domain; the client
(nctf_bringup.foxglove_client, the `websockets` package) connects with the foxglove.sdk.v1
subprotocol (the SDK's name for the Foxglove WebSocket protocol), reads the advertised
channels and schemas, subscribes to /stage/state and decodes the CDR bytes with rosbags
from the advertised schema. An open-loop run started through the view's service (as
Foxglove's Service Call panel does) must move the laser position in what the client
decodes. Clients that come and go, or send garbage, leave the view and the graph
running. A recorded bag replayed into a view shows up the same way.
"""

from __future__ import annotations

import subprocess

import pytest
from graph_helpers import REPO_INSTALL, Graph
from nctf_bringup.bag import schemas
from nctf_bringup.bag.synthetic import write_step_bag
from nctf_bringup.foxglove_client import FoxgloveClient, typestore_for, view_url

pytestmark = pytest.mark.slow

LIB = REPO_INSTALL / "nctf_bringup" / "lib" / "nctf_bringup"


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    if not (LIB / "foxglove_view").is_file():
        pytest.fail(f"{LIB} has no foxglove_view: run ./scripts/setup.sh first")
    with Graph("auto", run_dir=tmp_path_factory.mktemp("view"), time_mode="lockstep",
               seed=1, view=True, view_params={"port": 0, "max_rate_hz": 200.0}) as g:
        yield g, view_url(g)


def decoded_positions(client: FoxgloveClient, sub: int, store, type_name: str):
    return [(t, store.deserialize_cdr(data, type_name))
            for t, data in client.got.messages.get(sub, [])]


def test_channels_schemas_and_a_run_started_through_the_view_seen_in_decoded_state(graph):
    g, url = graph
    with FoxgloveClient(url) as c:
        c.until(lambda: c.got.server_info is not None, 10, "serverInfo")
        caps = set(c.got.server_info["capabilities"])
        assert {"services", "parameters", "time"} <= caps, caps
        c.until(lambda: {"/stage/state", "/controller/state", "/stage/current_command"}
                <= set(c.got.channels), 30, "advertised graph topics")
        ch = c.got.channels["/stage/state"]
        assert (ch["encoding"], ch["schemaEncoding"], ch["schemaName"]) == (
            "cdr", "ros2msg", "nctf_msgs/msg/StageState")
        assert ch["schema"] == schemas.message_definition("nctf_msgs/msg/StageState")
        assert "/parameter_events" not in c.got.channels
        store = typestore_for(ch)
        sub = c.subscribe("/stage/state")
        c.until(lambda: len(c.got.messages.get(sub, [])) >= 20, 30, "stage/state messages")
        # composed: the view takes the stage's samples in-process, not over DDS
        stage_log = next(p.log for p in g.procs if p.spec.key == "stage").read_text()
        assert "a client subscribed to /stage/state: taken in-process" in stage_log
        before = decoded_positions(c, sub, store, ch["schemaName"])
        # log time = the sample's sim-time stamp, as in the bags
        for t, m in before:
            assert t == m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        idx = [m.sample_index for _t, m in before]
        assert idx == sorted(idx)  # in order (a lockstep resend repeats one)
        x0 = before[-1][1].position_m

        # An open-loop run through the view's service, CDR-encoded as Foxglove does.
        from nctf_msgs.srv import RunOpenLoop
        from rclpy.serialization import deserialize_message, serialize_message

        c.until(lambda: "/tuner/run_open_loop" in c.got.services, 30, "tuner services")
        svc = c.got.services["/tuner/run_open_loop"]
        assert svc["request"]["schemaName"] == "nctf_msgs/srv/RunOpenLoop_Request"
        assert svc["request"]["encoding"] == "cdr"
        call = c.call_service("/tuner/run_open_loop", serialize_message(RunOpenLoop.Request(
            current_a=1.0, duration_s=0.05, record_s=0.3, load_nct=False)))
        c.until(lambda: call in c.got.responses or call in c.got.failures, 180,
                "open-loop response")
        assert call not in c.got.failures, c.got.failures[call]
        enc, payload = c.got.responses[call]
        res = deserialize_message(payload, RunOpenLoop.Response)
        assert enc == "cdr" and res.success, res.message
        c.pump(1.0)
        after = decoded_positions(c, sub, store, ch["schemaName"])
        moved = max(abs(m.position_m - x0) for _t, m in after[len(before):])
        assert moved > 0.1 * abs(res.final_displacement_m) > 0, (moved, res.message)
        # server time: sim time, up to the newest sample's (broadcast after the sample's
        # frame: on a loaded machine a 1 s pump once ended with the sample at 4.0772 s
        # and the last time frame at 4.053 s)
        c.until(lambda: c.got.times and c.got.times[-1] >= after[-1][0], 10,
                f"server time at the newest sample's {after[-1][0]} ns (last: "
                f"{c.got.times[-1:]})")


def test_parameters_are_read_and_set_through_the_view_and_a_refusal_keeps_the_value(graph):
    _g, url = graph
    kp = "/nctf_controller.kp_a_s_per_m"
    mass = "/ballscrew_sim.table_mass_kg"
    coulomb = "/ballscrew_sim.friction.coulomb_nm"

    def values(c: FoxgloveClient, rid: str) -> dict:
        c.until(lambda: rid in c.got.parameters, 60, f"parameterValues {rid}")
        return {p["name"]: p.get("value") for p in c.got.parameters[rid]}

    with FoxgloveClient(url) as c:
        c.until(lambda: c.got.server_info is not None, 10, "serverInfo")
        c.send_json({"op": "getParameters", "parameterNames": [kp, mass, coulomb],
                     "id": "get1"})
        got = values(c, "get1")
        assert set(got) == {kp, mass, coulomb} and got[mass] > 0, got
        new_kp = float(got[kp]) + 1.0
        c.send_json({"op": "setParameters", "id": "set1", "parameters": [
            {"name": kp, "value": new_kp}, {"name": mass, "value": -3.0}]})
        after = values(c, "set1")
        assert after[kp] == new_kp  # set on the controller
        assert after[mass] == got[mass]  # -3 kg refused by the simulator: unchanged
        c.send_json({"op": "getParameters", "parameterNames": [], "id": "all"})
        every = values(c, "all")
        assert {kp, mass, coulomb, "/nctf_tuner.start_position_m"} <= set(every)
        assert not any(n.startswith("/foxglove_view.") for n in every)


def test_clients_that_come_and_go_or_send_garbage_leave_the_view_and_graph_running(graph):
    g, url = graph
    from nctf_bringup.foxglove_client import OLD_SUBPROTOCOL
    from websockets.exceptions import InvalidStatus

    with pytest.raises(InvalidStatus) as refused:  # the protocol's old name alone
        FoxgloveClient(url, subprotocols=(OLD_SUBPROTOCOL,))
    assert refused.value.response.status_code == 400
    for i in range(15):  # connect, sometimes subscribe, drop without unsubscribing
        with FoxgloveClient(url) as c:
            if i % 2:
                c.until(lambda c=c: "/stage/state" in c.got.channels, 30, "advertise")
                c.subscribe("/stage/state")
                c.pump(0.2)
    with FoxgloveClient(url) as bad:
        bad.until(lambda: "/stage/state" in bad.got.channels, 30, "advertise")
        bad.send_raw("this is not json")
        bad.send_raw('{"op": "noSuchOp"}')
        bad.send_raw(b"\xff\x00garbage")
        bad.subscribe_channel_id(987654)  # no such channel
        bad.send_raw(b"\x02\x01\x00")  # a cut service call request
        bad.pump(1.0)
        texts = " | ".join(s["message"] for s in bad.got.statuses)
        assert any(s["level"] == 2 for s in bad.got.statuses), bad.got.statuses
        assert "987654" in texts, texts  # the unknown channel is named
    with FoxgloveClient(url) as c:  # a garbage service payload: a clear failure
        c.until(lambda: "/tuner/run_open_loop" in c.got.services, 30, "services")
        call = c.call_service("/tuner/run_open_loop", b"\x00\x01\x00\x00\x07")
        c.until(lambda: call in c.got.failures or call in c.got.responses, 30, "failure")
        assert "not a CDR nctf_msgs/srv/RunOpenLoop request" in c.got.failures[call]
        sub = c.subscribe("/stage/state")
        c.until(lambda: len(c.got.messages.get(sub, [])) >= 10, 30, "stage/state again")
    assert all(g.alive().values()), g.alive()


def test_a_replayed_bag_shows_up_in_the_view_with_its_sim_times(tmp_path):
    closed, written = write_step_bag(tmp_path / "bag", n=1500)
    with Graph("auto", run_dir=tmp_path / "run", nodes=(), view=True,
               view_params={"port": 0, "max_rate_hz": 200.0}) as g:
        url = view_url(g)
        replay = subprocess.Popen(
            ["timeout", "-s", "KILL", "120", str(LIB / "replay_node"), "--ros-args",
             "-p", f"bag:={tmp_path / 'bag'}", "-p", "rate:=1.0", "-p", "wait_subscribers:=1",
             "-p", "topics:=[/stage/state, /experiment_markers]"],
            env=g.env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            start_new_session=True, stdin=subprocess.DEVNULL)
        try:
            with FoxgloveClient(url) as c:
                c.until(lambda: {"/stage/state", "/experiment_markers"} <= set(c.got.channels),
                        60, "the replay's topics advertised")
                state = c.subscribe("/stage/state")
                markers = c.subscribe("/experiment_markers")
                out, _ = replay.communicate(timeout=120)
                assert replay.returncode == 0, out[-3000:]
                c.pump(1.0)
                store = typestore_for(c.got.channels["/stage/state"])
                got = [(t, store.deserialize_cdr(d, "nctf_msgs/msg/StageState"))
                       for t, d in c.got.messages.get(state, [])]
                mstore = typestore_for(c.got.channels["/experiment_markers"])
                phases = [mstore.deserialize_cdr(d, "nctf_msgs/msg/ExperimentMarker").phase
                          for _t, d in c.got.messages.get(markers, [])]
        finally:
            if replay.poll() is None:
                replay.kill()
                replay.wait(10)
    assert len(got) > 20, len(got)
    idx = [m.sample_index for _t, m in got]
    assert idx == sorted(idx)
    assert all(t == m.sample_index * 200_000 for t, m in got)  # the bag's sim times
    assert phases == ["start", "stop"], phases


def test_a_port_in_use_stops_the_view_with_a_clear_error(tmp_path):
    import socket

    from graph_helpers import domain_id, ros_env

    with socket.socket() as taken, domain_id() as dom:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        run = subprocess.run(
            ["timeout", "-s", "KILL", "60", str(LIB / "foxglove_view"), "--ros-args",
             "-p", f"port:={port}"],
            env=ros_env(domain=dom, ros_home=tmp_path), capture_output=True, text=True,
            timeout=70, start_new_session=True, stdin=subprocess.DEVNULL)
    assert run.returncode == 2, run.stderr[-2000:]
    assert f"foxglove_view: cannot serve on 127.0.0.1:{port}" in run.stderr, run.stderr
