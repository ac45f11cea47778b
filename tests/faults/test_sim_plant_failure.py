"""A plant that fails numerically trips the drive with an error: the samples go on with
the last readings, 0 A and the fault `numerical`; the simulator node stays up and serves
its services, refuses to start anything new, and a reset with sane parameters recovers
(found by the
parameter fuzz of tests/faults/test_faults_requests.py: an accepted laser noise of 1e300 m
overflowed the laser count a few samples after a reset and the exception killed the node).
In-process: the node's callbacks are called directly."""

from __future__ import annotations

import dataclasses
import math

import pytest
from ballscrew_sim.params import StageParams
from ballscrew_sim.plant import FAULT_NUMERICAL, BallscrewPlant
from ballscrew_sim.sim_node import SimNode
from graph_helpers import in_process_node
from nctf_common.cdr import read_stage_state
from nctf_controller.controller_node import ControllerNode
from nctf_msgs.msg import CurrentCommand
from nctf_msgs.srv import GetRun, ResetStage, RunUntil, StartRun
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


def test_a_failing_plant_trips_the_drive_with_an_error_and_a_reset_recovers(sim):
    # a plant the parameter checks would refuse, put in place as extreme values that got
    # past them would
    sim.core.plant = BallscrewPlant(dataclasses.replace(StageParams(), laser_noise_std_m=1e300))
    k0 = sim.k
    for _ in range(100):  # 83% of draws overflow the count: a failure within a few samples
        _advance(sim)  # must not raise
        if sim.core.failed:
            break
    assert "the plant failed at sample" in sim.core.failed and "stage/reset" in sim.core.failed
    k_failed = sim.k
    assert k_failed - k0 < 100
    # as a tripped drive: the samples go on, with the last readings, 0 A and the fault
    # (so a run under way ends with it rather than waiting for samples)
    published = []
    sim.stage_publishers.state.publish = published.append
    for _ in range(3):
        _advance(sim)
    assert sim.k == k_failed + 3
    states = [read_stage_state(b) for b in published]
    assert [st[2] for st in states] == [k_failed + 1, k_failed + 2, k_failed + 3]
    assert all(st[4] == 0.0 and st[6] == FAULT_NUMERICAL for st in states), states
    assert len({st[3] for st in states}) == 1 and math.isfinite(states[0][3])

    res = sim._on_release(Trigger.Request(), Trigger.Response())
    assert not res.success and "the plant failed" in res.message
    if sim.lockstep:
        res = sim._on_run_until(RunUntil.Request(until_index=sim.k + 10), RunUntil.Response())
        assert not res.success and "the plant failed" in res.message

    # sane parameters (the node's own are; setting one marks them for the next reset)
    assert sim.set_parameters([Parameter("laser_noise_std_m", value=0.7e-9)])[0].successful
    res = sim._on_reset(ResetStage.Request(position_m=10e-3), ResetStage.Response())
    assert res.success, res.message
    assert not sim.core.failed
    k = sim.k
    for _ in range(5):
        _advance(sim)
    assert sim.k == k + 5


def test_a_run_under_way_when_the_plant_fails_ends_with_the_fault_not_a_stall():
    """Simulator and controller wired by hand (each one's published bytes handed to the
    other's callback): an open-loop run whose plant fails part-way completes its samples
    and reports the fault, where a stage that stopped publishing left the tuner to time
    out with "simulator not answering"."""
    with in_process_node(SimNode) as sim:
        ctrl = ControllerNode()
        try:
            to_ctrl, to_sim = [], []
            sim.stage_publishers.state.publish = to_ctrl.append
            ctrl.pub_cmd.publish = to_sim.append
            ctrl.pub_state.publish = lambda _msg: None
            n = 400
            req = StartRun.Request(run_id="r", mode="open_loop", current_a=0.5,
                                   current_duration_s=1.0, reference_index=[0],
                                   reference_m=[10e-3], n_samples=n, start_index=-1)
            assert ctrl._on_start_run(req, StartRun.Response()).success
            sim._publish_sample()
            for step in range(4 * n):
                if step == 100:  # part-way: a plant whose laser count overflows
                    sim.core.plant = BallscrewPlant(dataclasses.replace(
                        StageParams(), laser_noise_std_m=1e300))
                assert to_ctrl, f"the stage published nothing after sample {sim.k}"
                ctrl._on_state(to_ctrl.pop(0))
                sim._on_command(to_sim.pop(0))
                res = ctrl._on_get_run(GetRun.Request(run_id="r"), GetRun.Response())
                if res.done:
                    break
            assert sim.core.failed, "the plant did not fail: the test proves nothing"
            assert res.done and res.samples_done == n, (res.done, res.samples_done)
            assert res.fault == FAULT_NUMERICAL
            # a new run is refused by the stage with the reason
            res = sim._on_run_until(RunUntil.Request(until_index=sim.k + 10),
                                    RunUntil.Response())
            assert not res.success and "the plant failed at sample" in res.message
        finally:
            ctrl.destroy_node()
