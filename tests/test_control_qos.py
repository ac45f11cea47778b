"""The control loop's QoS follows the time mode: reliable in lockstep, best effort in
realtime (docs/faults.md: a restarted reliable reader was sent seconds of old samples).

The nodes are built in-process (no spinning) and their subscriptions inspected; the graph
launcher's command line is checked without starting anything.
"""

from __future__ import annotations

import pytest
from ballscrew_sim.sim_node import SimNode
from graph_helpers import graph, in_process_node
from nctf_controller.controller_node import ControllerNode
from rclpy.qos import ReliabilityPolicy

RELIABLE, BEST_EFFORT = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT


def reliability(node, topic: str) -> ReliabilityPolicy:
    (sub,) = [s for s in node.subscriptions if s.topic_name == topic]
    return sub.qos_profile.reliability


@pytest.mark.parametrize(("args", "expected"), [
    ([], RELIABLE),
    (["--ros-args", "-p", "control_reliability:=best_effort"], BEST_EFFORT),
])
def test_controller_stage_state_subscription_reliability(args, expected):
    with in_process_node(ControllerNode, args) as node:
        assert reliability(node, "/stage/state") == expected


def test_controller_refuses_an_unknown_reliability_naming_the_choices():
    args = ["--ros-args", "-p", "control_reliability:=sometimes"]
    with (pytest.raises(ValueError, match="'sometimes': expected reliable or best_effort"),
          in_process_node(ControllerNode, args)):
        pass


def test_control_reliability_is_read_only():
    from rclpy.parameter import Parameter

    with in_process_node(ControllerNode) as node:
        (res,) = node.set_parameters([Parameter("control_reliability", value="best_effort")])
        assert not res.successful and "read-only" in res.reason, res
        assert node.get_parameter("control_reliability").value == "reliable"


@pytest.mark.parametrize(("mode", "expected"), [("lockstep", RELIABLE),
                                                ("realtime", BEST_EFFORT)])
def test_simulator_command_subscription_follows_its_time_mode(mode, expected):
    with in_process_node(SimNode, ["--ros-args", "-p", f"time_mode:={mode}"]) as node:
        assert reliability(node, "/stage/current_command") == expected


@pytest.mark.parametrize(("mode", "best_effort"), [(None, False), ("lockstep", False),
                                                   ("realtime", True)])
def test_graph_starts_the_controller_best_effort_in_realtime_only(mode, best_effort):
    g = graph.Graph(0, time_mode=mode)
    cmd = g.command(graph.NODE_BY_KEY["controller"])
    assert ("control_reliability:=best_effort" in cmd) == best_effort, cmd
    assert not any("control_reliability" in a for a in g.command(graph.NODE_BY_KEY["sim"]))
