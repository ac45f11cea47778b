"""The controller's per-sample logic without ROS (nctf_controller.control_loop): a
resent sample gets the same answer, missed samples are held and counted, a stage reset
or a restarted simulator ends a run with a fault that says so, and a run restores the
controller's set-up when it ends."""

from __future__ import annotations

import math

import pytest
from nctf_common.timing import SAMPLE_PERIOD_S
from nctf_controller.control_law import IDLE, OPEN_LOOP, ControllerCore
from nctf_controller.control_loop import ControlLoop
from nctf_controller.runs import RunSpec
from nctf_controller.stage import ControlSetup

X0 = 5e-3


class Log:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, msg: str) -> None:
        self.lines.append(("info", msg))

    def warn(self, msg: str, *, throttle_duration_sec: float | None = None) -> None:
        self.lines.append(("warn", msg))

    def error(self, msg: str, *, throttle_duration_sec: float | None = None) -> None:
        self.lines.append(("error", msg))


def loop() -> tuple[ControlLoop, Log]:
    log = Log()
    return ControlLoop(ControllerCore(SAMPLE_PERIOD_S, 6.0), log), log


def arm(lp: ControlLoop, start: int, n: int = 5, current_a: float = 1.0) -> None:
    spec = RunSpec("r", ControlSetup.open_loop(current_a, math.inf), [0], [X0], n).validate()
    ok, _ = lp.runs.arm(spec, start)
    assert ok


def sample(lp: ControlLoop, k: int, resets: int = 0):
    return lp.on_sample(k, X0, 0.0, False, "", resets)


def test_each_sample_is_answered_and_a_resent_one_gets_the_same_answer():
    lp, log = loop()
    lp.apply(ControlSetup.open_loop(0.7))
    first = sample(lp, 0)
    assert first.fresh and first.current_a == pytest.approx(0.7)
    assert log.lines[0][0] == "info" and "first stage sample: 0" in log.lines[0][1]
    again = sample(lp, 0)
    assert not again.fresh and again.current_a == first.current_a


def test_an_armed_run_starts_at_its_index_and_restores_the_set_up_after_it():
    lp, _ = loop()
    arm(lp, start=3, n=4, current_a=1.5)
    answers = [sample(lp, k).current_a for k in range(9)]
    assert answers[:3] == [0.0, 0.0, 0.0]  # idle until the run's start index
    assert answers[3:7] == pytest.approx([1.5] * 4)
    assert answers[7:] == [0.0, 0.0] and lp.setup.mode == IDLE  # restored
    run, going, _ = lp.runs.lookup("r")
    assert run is not None and not going and run.fault == "" and run.i == 4


def test_missed_samples_are_held_in_the_run_and_counted():
    lp, log = loop()
    arm(lp, start=0, n=10)
    sample(lp, 0)
    sample(lp, 4)  # 1, 2, 3 never came (realtime, the controller fell behind)
    assert lp.missed_samples == 3 and lp.runs.run.i == 5
    assert any(level == "warn" and "missed 3 stage sample(s)" in m for level, m in log.lines)


def test_a_stage_reset_mid_run_ends_it_with_that_fault():
    lp, _ = loop()
    arm(lp, start=0, n=10)
    for k in range(3):
        sample(lp, k)
    sample(lp, 4, resets=1)  # the stage was reset: a fresh index and a new reset count
    run, _, _ = lp.runs.lookup("r")
    assert run.fault == "stage reset mid-run (sample 2 -> 4)" and run.i == 3
    assert lp.missed_samples == 0  # a reset is not missed samples


def test_a_restarted_simulator_ends_an_armed_run_unstarted():
    lp, log = loop()
    for k in range(100, 103):
        sample(lp, k)
    arm(lp, start=200)
    sample(lp, 0)  # the index went back: a new simulator
    run, _, _ = lp.runs.lookup("r")
    assert run.i == 0 and "simulator restarted (sample index went back from 102 to 0)" in run.fault
    assert lp.runs.armed is None


def test_idle_aborts_a_going_run_keeping_its_trace():
    lp, _ = loop()
    lp.apply(ControlSetup(OPEN_LOOP, {"current_a": 0.2}))
    arm(lp, start=0, n=10)
    sample(lp, 0)
    sample(lp, 1)
    assert lp.abort_run() == "r"
    run, _, _ = lp.runs.lookup("r")
    assert run.fault == "aborted: controller set idle" and run.i == 2
    assert lp.setup.mode == OPEN_LOOP  # the set-up before the run is back
