"""The controller node's run bookkeeping across a simulator restart, in-process: stage
samples are fed to its callback as the CDR bytes the simulator sends, so nothing depends
on DDS timing. A run armed for a start index of the old simulator must end unstarted
with the reason, never start on the new simulator's timeline. A controller that hears no
stage sample says so."""

from __future__ import annotations

import pytest
from graph_helpers import in_process_node
from nctf_common.cdr import stage_state
from nctf_controller.controller_node import ControllerNode
from nctf_msgs.srv import GetRun, StartRun


@pytest.fixture
def controller():
    with in_process_node(ControllerNode) as node:
        yield node


def feed(node: ControllerNode, k: int, x_m: float = 5e-3) -> None:
    node._on_state(stage_state(0, 0, k, x_m, 0, 0.0, False, False, ""))


def start_run(node: ControllerNode, run_id: str, start_index: int) -> StartRun.Response:
    return node._on_start_run(StartRun.Request(
        run_id=run_id, mode="open_loop", current_a=0.5, current_duration_s=0.01,
        reference_index=[0], reference_m=[5e-3], n_samples=50, start_index=start_index),
        StartRun.Response())


def get_run(node: ControllerNode, run_id: str) -> GetRun.Response:
    return node._on_get_run(GetRun.Request(run_id=run_id), GetRun.Response())


def test_a_run_armed_before_a_simulator_restart_ends_unstarted_with_the_reason(controller):
    for k in range(1000, 1010):  # the old simulator, held at 1010 by a reset
        feed(controller, k)
    assert start_run(controller, "r1", 1010).success
    for k in range(0, 1100):     # the new one counts from 0, past the old start index
        feed(controller, k)
    res = get_run(controller, "r1")
    assert res.done and res.samples_done == 0
    assert "not started: simulator restarted" in res.fault
    assert "1009 to 0" in res.fault, res.fault
    assert controller.runs.run is None and controller.runs.armed is None


def test_a_run_armed_without_a_restart_starts_at_its_index_and_completes(controller):
    for k in range(1000, 1010):
        feed(controller, k)
    assert start_run(controller, "r2", 1010).success
    for k in range(1010, 1070):
        feed(controller, k)
    res = get_run(controller, "r2")
    assert res.done and res.fault == "" and res.samples_done == 50
    assert res.start_index == 1010


def test_a_controller_that_hears_no_stage_says_so_once(controller):
    (msg,) = controller.check_stage_heard()  # no simulator on this private domain
    assert "no stage/state sample" in msg and "ROS_DOMAIN_ID" in msg
    assert controller._no_stage_timer.is_canceled()
    assert controller.check_stage_heard() == []  # once


def test_a_controller_that_heard_the_stage_does_not_warn(controller):
    feed(controller, 0)
    assert controller.check_stage_heard() == []
    assert controller._no_stage_timer.is_canceled()
