"""The per-sample publishers' history depth is a start-up parameter, `stream_depth`, of
the simulator (stage/state, stage/truth) and the controller (stage/current_command,
controller/state): how far a reliable reader (a recorder) may lag without losing
samples, against how long a lagging reader is deaf while it is repaired (docs/faults.md,
"The DDS set-up these rest on"). Nodes built in-process."""

from __future__ import annotations

import pytest
from ballscrew_sim.sim_node import SimNode
from graph_helpers import in_process_node
from nctf_common.qos import STREAM_DEPTH, STREAM_DEPTH_MAX
from nctf_controller.controller_node import ControllerNode
from rclpy.exceptions import InvalidParameterTypeException
from rclpy.parameter import Parameter

TOPICS = {SimNode: ("/stage/state", "/stage/truth"),
          ControllerNode: ("/stage/current_command", "/controller/state")}


def depths(node) -> dict[str, int]:
    return {p.topic_name: p.qos_profile.depth for p in node.publishers
            if p.topic_name in TOPICS[type(node)]}


def depth_args(value: object) -> list[str]:
    return ["--ros-args", "-p", f"stream_depth:={value}"]


@pytest.mark.parametrize("make", [SimNode, ControllerNode])
def test_stream_depth_defaults_to_one_second_and_is_taken_at_start_up(make):
    with in_process_node(make) as node:
        assert depths(node) == dict.fromkeys(TOPICS[make], STREAM_DEPTH)
    assert STREAM_DEPTH == 5000  # 1 s at 5 kHz: docs/faults.md's measured choice
    with in_process_node(make, depth_args(20000)) as node:
        assert depths(node) == dict.fromkeys(TOPICS[make], 20000)


@pytest.mark.parametrize("make", [SimNode, ControllerNode])
@pytest.mark.parametrize("bad", [0, -5, STREAM_DEPTH_MAX + 1])
def test_a_stream_depth_out_of_range_refuses_start_up_naming_the_range(make, bad):
    with (pytest.raises(ValueError, match="stream_depth .*expected an integer number of "
                                          f"samples from 1 to {STREAM_DEPTH_MAX}"),
          in_process_node(make, depth_args(bad))):
        pass


@pytest.mark.parametrize("make", [SimNode, ControllerNode])
@pytest.mark.parametrize("bad", ["2.5", "deep"])
def test_a_stream_depth_not_an_integer_is_refused_by_rclpy_naming_the_type(make, bad):
    with (pytest.raises(InvalidParameterTypeException, match="stream_depth.*INTEGER"),
          in_process_node(make, depth_args(bad))):
        pass


@pytest.mark.parametrize("make", [SimNode, ControllerNode])
def test_stream_depth_cannot_change_on_a_running_node(make):
    with in_process_node(make) as node:
        (res,) = node.set_parameters([Parameter("stream_depth", value=100)])
        assert not res.successful and "read-only" in res.reason, res
        assert depths(node) == dict.fromkeys(TOPICS[make], STREAM_DEPTH)
