"""Custom nctf_msgs types travel between two separate processes over DDS.

The module holds its own ROS_DOMAIN_ID (conftest's graph_env), discovers on this host
only, and stops the processes it started by PID. Uses the workspace install built by
scripts/setup.sh.
"""

from __future__ import annotations

import json

import pytest
from graph_helpers import REPO_INSTALL, RosProcess, domain_id, peer_cmd, ros_env, run_peer

pytestmark = pytest.mark.slow


def test_stage_state_message_published_by_one_process_is_received_by_another(
        graph_env, tmp_path):
    with RosProcess(peer_cmd(["publish-stage-state"]), graph_env,
                    tmp_path / "publisher.log", deadline_s=90) as pub:
        echo = run_peer(["echo-stage-state", "--timeout", "30"], graph_env, timeout=40)
        assert echo.returncode == 0, (echo.stderr, pub.output())
        got = json.loads(echo.stdout.strip().splitlines()[-1])
        assert pub.stop() == 0, pub.output()
    assert got["type"] == "nctf_msgs.msg._stage_state.StageState"
    k = got["sample_index"]
    assert got["position_m"] == pytest.approx(k * 1.24e-9, rel=0, abs=1e-18)
    assert got["encoder_count"] == -k
    assert got["current_a"] == 0.5
    assert got["amplifier_saturated"] is (k % 2 == 1)


def test_reset_stage_service_call_between_two_processes(graph_env, tmp_path):
    with RosProcess(peer_cmd(["serve-reset"]), graph_env, tmp_path / "server.log",
                    deadline_s=90) as server:
        call = run_peer(["call-reset", "--position", "0.0125", "--timeout", "30"],
                        graph_env, timeout=40)
        assert call.returncode == 0, (call.stderr, server.output())
        response = json.loads(call.stdout.strip().splitlines()[-1])
        assert server.stop() == 0, server.output()
    assert response == {"success": True, "message": "reset to 0.0125 m", "sample_index": 0}


def test_every_nctf_msgs_type_travels_between_two_processes(graph_env, tmp_path):
    """Every message type published and every service type called across processes (the
    typesupports nctf_msgs builds are what rclpy on rmw_fastrtps_cpp needs: its
    CMakeLists.txt), and each type's definition installed where `ros2 interface` and
    the bag tooling read it."""
    from nctf_msgs import msg, srv

    msgs = sorted(n for n in dir(msg) if n[0].isupper())
    srvs = sorted(n for n in dir(srv) if hasattr(getattr(srv, n), "Request"))
    assert len(msgs) >= 8 and len(srvs) >= 17, (msgs, srvs)
    with RosProcess(peer_cmd(["serve-all-types"]), graph_env, tmp_path / "server.log",
                    deadline_s=120) as server:
        check = run_peer(["check-all-types", "--timeout", "60"], graph_env, timeout=90)
        assert check.returncode == 0, (check.stderr, server.output())
        got = json.loads(check.stdout.strip().splitlines()[-1])
        assert server.stop() == 0, server.output()
    assert got["heard"] == msgs
    assert got["answered"] == {n: f"{n} served" for n in srvs}
    share = REPO_INSTALL / "nctf_msgs" / "share" / "nctf_msgs"
    index = (REPO_INSTALL / "nctf_msgs" / "share" / "ament_index" / "resource_index" /
             "rosidl_interfaces" / "nctf_msgs").read_text().split()
    for kind, names in (("msg", msgs), ("srv", srvs)):
        for n in names:
            assert (share / kind / f"{n}.{kind}").is_file(), f"{kind}/{n}.{kind}"
            assert (share / kind / f"{n}.idl").is_file(), f"{kind}/{n}.idl"
            assert f"{kind}/{n}.{kind}" in index and f"{kind}/{n}.idl" in index, n


def test_processes_on_different_domains_do_not_see_each_other(tmp_path):
    with domain_id() as dom_a, domain_id() as dom_b:
        env_a = ros_env(install=REPO_INSTALL, domain=dom_a, ros_home=tmp_path / "a")
        env_b = ros_env(install=REPO_INSTALL, domain=dom_b, ros_home=tmp_path / "b")
        with RosProcess(peer_cmd(["serve-reset"]), env_a, tmp_path / "server.log",
                        deadline_s=60):
            call = run_peer(["call-reset", "--timeout", "3"], env_b, timeout=20)
    assert call.returncode == 1, call.stdout
