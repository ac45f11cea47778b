"""The controller follows the simulator's time mode: in lockstep its stage/state
subscription is reliable, in realtime best effort (docs/faults.md: a restarted reliable
reader was sent seconds of old samples). A gap in sample indexes is samples it missed,
held in a run's trace and counted; a new StageState reset_count is a stage reset.

The nodes are built in-process and fed by calling their callbacks; the graph launcher's
command line is checked without starting anything.
"""

from __future__ import annotations

import pytest
from ballscrew_sim.sim_node import SimNode
from graph_helpers import graph, in_process_node
from nctf_common.cdr import stage_state
from nctf_controller.controller_node import ControllerNode
from nctf_msgs.srv import GetRun, StartRun
from rclpy.qos import ReliabilityPolicy

RELIABLE, BEST_EFFORT = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT


def reliability(node, topic: str) -> ReliabilityPolicy:
    (sub,) = [s for s in node.subscriptions if s.topic_name == topic]
    return sub.qos_profile.reliability


def mode_args(mode: str) -> list[str]:
    return ["--ros-args", "-p", f"time_mode:={mode}"]


@pytest.mark.parametrize(("args", "expected"), [
    ([], RELIABLE), (mode_args("lockstep"), RELIABLE), (mode_args("realtime"), BEST_EFFORT),
])
def test_controller_stage_state_subscription_follows_the_time_mode(args, expected):
    with in_process_node(ControllerNode, args) as node:
        assert reliability(node, "/stage/state") == expected


def test_controller_refuses_an_unknown_time_mode_naming_the_choices():
    with (pytest.raises(ValueError, match="'sometimes': expected lockstep or realtime"),
          in_process_node(ControllerNode, mode_args("sometimes"))):
        pass


def test_controller_time_mode_is_read_only():
    from rclpy.parameter import Parameter

    with in_process_node(ControllerNode) as node:
        (res,) = node.set_parameters([Parameter("time_mode", value="realtime")])
        assert not res.successful and "read-only" in res.reason, res
        assert node.get_parameter("time_mode").value == "lockstep"


@pytest.mark.parametrize(("mode", "expected"), [("lockstep", RELIABLE),
                                                ("realtime", BEST_EFFORT)])
def test_simulator_command_subscription_follows_its_time_mode(mode, expected):
    with in_process_node(SimNode, mode_args(mode)) as node:
        assert reliability(node, "/stage/current_command") == expected


@pytest.mark.parametrize("mode", [None, "lockstep", "realtime"])
def test_graph_tells_the_controller_the_time_mode(mode):
    g = graph.Graph(0, time_mode=mode)
    cmd = g.command(graph.NODE_BY_KEY["controller"])
    told = [a for a in cmd if a.startswith("time_mode:=")]
    assert told == ([] if mode is None else [f"time_mode:={mode}"]), cmd


def _open_loop_run(node: ControllerNode, feed: list[tuple], n: int):
    """Arm an n-sample 1 A open-loop run at sample 1 and feed (index, position[, reset
    count]) samples."""
    req = StartRun.Request(run_id="r", mode="open_loop", current_a=1.0,
                           current_duration_s=1.0, reference_index=[0],
                           reference_m=[0.0], n_samples=n, start_index=1)
    assert node._on_start_run(req, StartRun.Response()).success
    for k, x, *resets in feed:
        node._on_state(stage_state(0, 0, k, x, 0, 0.0, False, False, "", *resets))
    return node._on_get_run(GetRun.Request(run_id="r"), GetRun.Response())


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_gap_without_a_reset_is_held_and_counted_in_the_run(mode):
    # samples 1, 2, then 6 (3, 4, 5 missed), 7: the table moves 1 um per sample
    feed = [(k, 5e-3 + k * 1e-6) for k in (0, 1, 2, 6, 7)]
    with in_process_node(ControllerNode, mode_args(mode)) as node:
        res = _open_loop_run(node, feed, 7)
    assert res.done and res.fault == "" and res.missed_samples == 3, res.message
    x = [round((p - 5e-3) * 1e6, 6) for p in res.position_m]
    assert x == [1, 2, 2, 2, 2, 6, 7]  # held over the missed samples, then on time
    assert list(res.command_a) == [1.0] * 7  # the stage held the 1 A command meanwhile
    assert res.time_s[-1] == pytest.approx(6 * 2e-4)
    assert "3 of them missed" in res.message


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
@pytest.mark.parametrize("after", [3, 6])
def test_a_new_reset_count_is_a_stage_reset_whatever_the_gap(mode, after):
    # a reset to where the table is (as a friction change does), next index or several
    # later (samples missed around it): a reset, never missed samples
    feed = [(0, 5e-3, 0), (1, 5e-3, 0), (2, 5e-3, 0), (after, 5e-3, 1)]
    with in_process_node(ControllerNode, mode_args(mode)) as node:
        res = _open_loop_run(node, feed, 7)
    assert res.done and "stage reset mid-run (sample 2 -> " in res.fault, res.fault
    assert res.missed_samples == 0


def test_held_samples_keep_the_reference_schedule_and_stop_at_the_run_end():
    from nctf_controller.runs import Run, RunSpec
    from nctf_controller.stage import ControlSetup

    spec = RunSpec("r", ControlSetup("nctf"), [0, 3], [0.0, 1e-6], n_samples=6).validate()
    run = Run(spec, start_index=100)
    run.hold(2)  # nothing recorded yet: nothing to hold
    assert run.i == 0 and run.missed == 0
    run.record(5e-3, run.reference(), 0.5, 0.4, False, False, "")
    run.hold(3)  # offsets 1, 2, 3: the step to 1 um at offset 3 is kept
    run.hold(9)  # only 2 samples are left in the run
    rec = run.to_record(2e-4)
    assert run.done and rec.missed_samples == 5
    assert rec.reference_m.tolist() == [0.0, 0.0, 0.0, 1e-6, 1e-6, 1e-6]
    assert rec.command_a.tolist() == [0.5] * 6 and rec.laser_m.tolist() == [5e-3] * 6


def test_simulator_counts_resets_and_friction_changes_in_stage_state():
    # the controller tells a reset from missed samples by reset_count alone, so every
    # service that puts the table at rest must bump it (and skip an index), and nothing
    # else may: the counts seen on stage/state after each call
    from nctf_common.cdr import read_stage_state as read_state
    from nctf_msgs.srv import ResetStage, SetFrictionCondition

    with in_process_node(SimNode, mode_args("lockstep")) as node:
        seen: list[tuple[int, int]] = []  # (sample index, reset count)
        node.stage_publishers.state.publish = lambda data: seen.append(
            (read_state(data)[2], read_state(data)[7]))
        node._publish_sample()
        node._publish_sample()  # a lockstep resend: same sample, same count
        # each service publishes the first sample after it (lockstep, not held)
        res = node._on_reset(ResetStage.Request(position_m=12e-3), ResetStage.Response())
        assert res.success, res.message
        res = node._on_friction(SetFrictionCondition.Request(condition="warm"),
                                SetFrictionCondition.Response())
        assert res.success, res.message
        bad = node._on_friction(SetFrictionCondition.Request(condition="no such"),
                                SetFrictionCondition.Response())
        assert not bad.success
        node._publish_sample()
    k0 = seen[0][0]
    assert seen == [(k0, 0), (k0, 0), (k0 + 1, 1), (k0 + 2, 2), (k0 + 2, 2)], seen


def test_each_of_the_loops_warnings_is_logged_on_its_own_node_logger_call():
    # rclpy keys a throttle to the line that logs: missed samples (throttled) then a
    # restarted simulator (not throttled) must both be logged, not raise in the callback
    with in_process_node(ControllerNode, mode_args("realtime")) as node:
        for k in (100, 101, 105, 3, 4):  # 102-104 missed, then a new simulator
            node._on_state(stage_state(0, 0, k, 5e-3, 0, 0.0, False, False, ""))
        assert node.loop.missed_samples == 3 and node.loop.last_k == 4
