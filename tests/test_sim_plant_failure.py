"""A plant that fails numerically stops the stage with an error; the simulator node stays
up and serves its services, and a reset with sane parameters recovers (found by the
parameter fuzz of tests/test_faults_requests.py: an accepted laser noise of 1e300 m
overflowed the laser count a few samples after a reset and the exception killed the node).
In-process: the node's callbacks are called directly."""

from __future__ import annotations

import dataclasses

import pytest
from ballscrew_sim.params import StageParams
from ballscrew_sim.plant import BallscrewPlant
from ballscrew_sim.sim_node import SimNode
from graph_helpers import in_process_node
from nctf_msgs.msg import CurrentCommand
from nctf_msgs.srv import ResetStage, RunUntil
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from std_srvs.srv import Trigger


@pytest.fixture(params=["lockstep", "realtime"])
def sim(request):
    with in_process_node(SimNode, ["--ros-args", "-p", f"time_mode:={request.param}"]) as n:
        yield n


def _advance(node: SimNode) -> None:
    """One sample as the node's own loop would take it (no DDS)."""
    if node.lockstep:
        node._on_command(serialize_message(CurrentCommand(sample_index=node.k,
                                                          current_a=0.0)))
    else:
        node.realtime_tick()


def test_a_failing_plant_stops_the_stage_with_an_error_and_a_reset_recovers(sim):
    # a plant the parameter checks would refuse, put in place as extreme values that got
    # past them would
    sim.plant = BallscrewPlant(dataclasses.replace(StageParams(), laser_noise_std_m=1e300))
    k0 = sim.k
    for _ in range(100):  # 83% of draws overflow the count: a failure within a few samples
        _advance(sim)  # must not raise
        if sim._failed:
            break
    assert "the plant failed at sample" in sim._failed and "stage/reset" in sim._failed
    k_failed = sim.k
    assert k_failed - k0 < 100
    _advance(sim)
    assert sim.k == k_failed, "a stopped stage does not advance"

    res = sim._on_release(Trigger.Request(), Trigger.Response())
    assert not res.success and "the plant failed" in res.message
    if sim.lockstep:
        res = sim._on_run_until(RunUntil.Request(until_index=sim.k + 10), RunUntil.Response())
        assert not res.success and "the plant failed" in res.message

    # sane parameters (the node's own are; setting one marks them for the next reset)
    assert sim.set_parameters([Parameter("laser_noise_std_m", value=0.7e-9)])[0].successful
    res = sim._on_reset(ResetStage.Request(position_m=10e-3), ResetStage.Response())
    assert res.success, res.message
    assert not sim._failed
    k = sim.k
    for _ in range(5):
        _advance(sim)
    assert sim.k == k + 5
