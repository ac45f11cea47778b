"""The simulator's sample_period_s is the graph's 5 kHz and fixed: another one was taken,
after which /clock went backwards at the next reset (stamps k * T) while the controller,
the tuner and the marker stamps went on at 0.2 ms without a word. A node that refuses
its start (this, or another bad start-up value) leaves nothing on the graph."""

from __future__ import annotations

import pytest
from ballscrew_sim.sim_node import SimNode
from graph_helpers import in_process_node
from nctf_common.timing import SAMPLE_PERIOD_S
from rclpy.parameter import Parameter


def test_another_sample_period_is_refused_at_start_up_naming_the_graphs():
    args = ["--ros-args", "-p", "sample_period_s:=0.0001"]
    with (pytest.raises(ValueError, match=r"sample_period_s 0.0001 s: the controller and "
                                          r"the tuner run at 0.0002 s"),
          in_process_node(SimNode, args)):
        pass


def test_the_sample_period_cannot_change_on_a_running_simulator():
    with in_process_node(SimNode) as node:
        (res,) = node.set_parameters([Parameter("sample_period_s", value=1e-4)])
        assert not res.successful and "read-only" in res.reason, res
        assert node.get_parameter("sample_period_s").value == SAMPLE_PERIOD_S
        assert node.plant.params.sample_period_s == SAMPLE_PERIOD_S


def _controller():
    from nctf_controller.controller_node import ControllerNode

    return ControllerNode()


def _view():
    from nctf_bringup.foxglove_view_node import FoxgloveViewNode

    return FoxgloveViewNode()


@pytest.mark.parametrize(("make", "args", "name"), [
    (SimNode, ["-p", "sample_period_s:=0.0001"], "ballscrew_sim"),
    (_controller, ["-p", "time_mode:=sometimes"], "nctf_controller"),
    (_view, ["-p", "max_rate_hz:=0.0", "-p", "port:=0"], "foxglove_view"),
])
def test_a_refused_start_leaves_no_node_on_the_graph(make, args, name):
    """The refused node is destroyed at once: as long as its exception was referenced
    (pytest keeps it) its participant went on announcing it, and a later test that got
    the same domain saw a ballscrew_sim that was not there."""
    import time

    import rclpy
    from graph_helpers import domain_id
    from rclpy.context import Context

    with domain_id() as dom:
        rclpy.init(domain_id=dom, args=["--ros-args", *args])
        try:
            with pytest.raises(ValueError) as refused:
                make()
        finally:
            rclpy.try_shutdown()
        ctx = Context()
        rclpy.init(context=ctx, domain_id=dom)
        try:
            probe = rclpy.create_node("_probe", context=ctx)
            seen, deadline = set(), time.monotonic() + 2.0  # 4 announcement periods
            while time.monotonic() < deadline and name not in seen:
                time.sleep(0.1)
                seen = {n for n, _ in probe.get_node_names_and_namespaces()}
            assert name not in seen, refused.value
            probe.destroy_node()
        finally:
            rclpy.try_shutdown(context=ctx)
