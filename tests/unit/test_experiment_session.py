"""The tuner's experiment lifecycle without ROS: one experiment at a time, tuner/cancel's
answers, errors as data with the controller left idle, the result saved and marked. The
stage and the ROS side are fakes that record what the session asked of them."""

from __future__ import annotations

import threading
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml
from nctf_controller.experiment_session import ExperimentSession, Ports
from nctf_controller.stage import CancelledError, RunRecord, StageError

WAIT_S = 10.0
"""Upper bound on any wait between the test's threads (they take milliseconds)."""


class FakeStage:
    """The stage side of the session; a lockstep stage (held between runs)."""

    def __init__(self, rest_error: StageError | None = None) -> None:
        self.cancel = threading.Event()
        self.samples_run = self.missed_samples = 0
        self.held = True
        self.marks: list[tuple[str, str, dict, bool]] = []
        self.releases = 0
        self.rest_error = rest_error

    def begin_group(self, kind: str) -> None:
        self.marks.append((kind, "start", {}, True))

    def mark_group(self, kind: str, phase: str, result: dict, success: bool) -> None:
        self.marks.append((kind, phase, result, success))

    def stop_at_rest(self) -> RunRecord:
        if self.rest_error is not None:
            raise self.rest_error
        z = np.zeros(3)
        return RunRecord(t_s=z, laser_m=np.full(3, 7.5e-3), reference_m=z, command_a=z,
                         current_a=z, saturated=z.astype(bool), frozen=z.astype(bool))

    def release(self) -> None:
        self.releases += 1


class Log:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, message: str) -> None:
        self.lines.append(("info", message))

    def warn(self, message: str) -> None:
        self.lines.append(("warn", message))

    def error(self, message: str) -> None:
        self.lines.append(("error", message))


class Fixture:
    """A session on a FakeStage, with the ports' calls recorded."""

    def __init__(self, results_dir: Path, bag: str = "", cancel_wait_s: float = WAIT_S,
                 stage: FakeStage | None = None, idle_error: StageError | None = None,
                 stop_error: StageError | None = None) -> None:
        self.stage, self.log = stage or FakeStage(), Log()
        self.progress: list[tuple[str, str, float]] = []
        self.idles = 0
        self.bags_stopped: list[str] = []

        def set_idle() -> None:
            self.idles += 1
            if idle_error is not None:
                raise idle_error

        def record_stop(path: str) -> str:
            self.bags_stopped.append(path)
            if stop_error is not None:
                raise stop_error
            return f"bag {path}: 12 messages"

        ports = Ports(record_start=lambda name: bag, record_stop=record_stop,
                      set_idle=set_idle,
                      progress=lambda *p: self.progress.append(p),
                      results_dir=lambda: str(results_dir))
        self.session = ExperimentSession(self.stage, ports, self.log, cancel_wait_s)


def response(**fields) -> SimpleNamespace:
    return SimpleNamespace(success=False, message="", **fields)


def in_background(fx: Fixture, name: str, experiment) -> tuple[threading.Thread, dict]:
    out: dict = {}

    def go() -> None:
        out["res"] = fx.session.run(name, response(result_file=""), experiment)

    th = threading.Thread(target=go, daemon=True)
    th.start()
    return th, out


def waiting_until(event: threading.Event, started: threading.Event, then):
    """An experiment that says it started, waits for `event`, then does `then()`."""
    def experiment() -> dict:
        started.set()
        assert event.wait(WAIT_S), "the test never let the experiment go on"
        return then()
    return experiment


def cancelled_by_the_stage(stage: FakeStage) -> dict:
    """What a RosStage run does once tuner/cancel set its event."""
    raise CancelledError("during run r-3 after 1200 of 5000 samples")


def test_a_second_experiment_while_one_runs_is_refused_naming_the_first(tmp_path):
    fx = Fixture(tmp_path)
    started, go_on = threading.Event(), threading.Event()
    th, out = in_background(fx, "run_open_loop",
                            waiting_until(go_on, started, lambda: {"alpha_per_s": 505.0}))
    assert started.wait(WAIT_S)
    second = fx.session.run("run_step", response(), lambda: pytest.fail("ran while busy"))
    assert (second.success, second.message) == (False, "busy: run_open_loop is running")
    go_on.set()
    th.join(WAIT_S)
    assert out["res"].success, out["res"].message
    assert out["res"].message.startswith("run_open_loop done in ")
    # free again: the next one runs
    assert fx.session.run("run_step", response(), lambda: {}).success


def test_a_finished_experiment_is_saved_marked_logged_and_the_stage_released(tmp_path):
    fx = Fixture(tmp_path, bag="/bags/x")
    res = response(result_file="")

    def experiment() -> dict:
        res.message = "alpha 505.0 1/s"  # what a reply writes
        return {"alpha_per_s": np.float64(505.0), "knots": np.arange(3)}

    fx.session.run("run_open_loop", res, experiment)
    assert res.success and res.message.startswith("run_open_loop done in ")
    assert res.message.endswith(" s; alpha 505.0 1/s")
    path = Path(res.result_file)
    assert path.parent == tmp_path and path.name.endswith("-run_open_loop.yaml")
    assert yaml.safe_load(path.read_text()) == {"alpha_per_s": 505.0, "knots": [0, 1, 2]}
    kind, phase, result, ok = fx.stage.marks[-1]
    assert (kind, phase, ok) == ("run_open_loop", "stop", True)
    assert result["alpha_per_s"] == 505.0
    assert fx.stage.marks[0][:2] == ("run_open_loop", "start")
    assert fx.stage.releases == 1 and fx.idles == 0
    assert fx.bags_stopped == ["/bags/x"]
    assert ("info", "bag /bags/x: 12 messages") in fx.log.lines
    assert fx.progress[0] == ("run_open_loop", "started", 0.0)
    assert fx.progress[-1] == ("run_open_loop", res.message, 1.0)


def test_the_result_goes_to_the_requests_output_dir_when_it_names_one(tmp_path):
    fx = Fixture(tmp_path / "default")
    handler = fx.session.handler("run_step", lambda req, res: {"x": 1})
    res = handler(SimpleNamespace(output_dir=str(tmp_path / "mine")), response(result_file=""))
    assert Path(res.result_file).parent == tmp_path / "mine"
    assert not (tmp_path / "default").exists()


def test_missed_samples_make_the_message_say_the_numbers_are_rough(tmp_path):
    fx = Fixture(tmp_path)
    fx.stage.missed_samples, fx.stage.samples_run = 4, 5000
    res = fx.session.run("run_step", response(), lambda: {})
    assert res.message.endswith("; realtime: the controller missed 4 of 5000 samples (held "
                                "in the traces), so these numbers are rough: use lockstep")


@pytest.mark.parametrize("error", [ValueError("no NCT yet: run the open-loop experiment"),
                                   StageError("service /stage/reset is not available")])
def test_a_refused_or_failed_experiment_answers_why_and_leaves_the_controller_idle(
        tmp_path, error):
    fx = Fixture(tmp_path)

    def experiment() -> dict:
        raise error

    res = fx.session.run("run_step", response(result_file=""), experiment)
    assert (res.success, res.message) == (False, f"run_step refused or failed: {error}")
    assert fx.idles == 1 and fx.stage.releases == 1
    assert fx.stage.marks[-1] == ("run_step", "stop", {"error": str(error)}, False)
    assert ("error", res.message) in fx.log.lines
    assert res.result_file == "" and not list(tmp_path.iterdir())
    assert fx.session.run("run_step", response(), lambda: {}).success  # free again


def test_a_controller_that_cannot_be_set_idle_is_logged_and_the_reason_still_answered(
        tmp_path):
    fx = Fixture(tmp_path, idle_error=StageError("controller not answering"))

    def experiment() -> dict:
        raise ValueError("unknown compensator 'Z'; have A, B, C")

    res = fx.session.run("run_step", response(), experiment)
    assert res.message == "run_step refused or failed: unknown compensator 'Z'; have A, B, C"
    assert ("error", "could not set the controller idle: controller not answering"
            ) in fx.log.lines


def test_cancel_with_nothing_running_says_so(tmp_path):
    fx = Fixture(tmp_path)
    assert fx.session.cancel() == (False, "nothing to cancel: no experiment is running")
    assert not fx.stage.cancel.is_set()


def test_cancel_stops_the_experiment_and_answers_with_its_message_once_free(tmp_path):
    fx = Fixture(tmp_path)
    started = threading.Event()
    th, out = in_background(fx, "run_step", waiting_until(
        fx.stage.cancel, started, lambda: cancelled_by_the_stage(fx.stage)))
    assert started.wait(WAIT_S)
    ok, message = fx.session.cancel()
    th.join(WAIT_S)
    res = out["res"]
    assert ok and message == res.message and not res.success
    assert message.startswith("run_step cancelled (tuner/cancel) during run r-3 after 1200 "
                              "of 5000 samples, after ")
    assert message.endswith(" s: controller idle, stage at rest at 7.500000 mm, 0 A; "
                            "lockstep: the stage is held there (stage/release lets it run on)")
    assert fx.idles == 1
    assert fx.stage.releases == 0  # held where it came to rest
    assert fx.stage.marks[-1] == ("run_step", "stop", {"error": message, "cancelled": True},
                                  False)
    assert res.result_file == ""
    # the next experiment starts with the cancel cleared
    assert fx.session.run("run_step", response(), lambda: {}).success
    assert not fx.stage.cancel.is_set()


def test_a_stage_that_does_not_come_to_rest_after_a_cancel_is_said_and_idled_again(tmp_path):
    stage = FakeStage(rest_error=StageError("the stage did not come to rest at 0 A"))
    fx = Fixture(tmp_path, stage=stage)
    started = threading.Event()
    th, out = in_background(fx, "run_step", waiting_until(
        stage.cancel, started, lambda: cancelled_by_the_stage(stage)))
    assert started.wait(WAIT_S)
    ok, message = fx.session.cancel()
    th.join(WAIT_S)
    assert ok and message == out["res"].message
    assert message.endswith(": controller set idle, but the stage did not come to rest at 0 A")
    assert fx.idles == 2


def test_an_experiment_that_ends_before_the_cancel_takes_effect_is_not_cancelled(tmp_path):
    fx = Fixture(tmp_path)
    started = threading.Event()
    th, out = in_background(fx, "run_step",
                            waiting_until(fx.stage.cancel, started, lambda: {"done": True}))
    assert started.wait(WAIT_S)
    ok, message = fx.session.cancel()
    th.join(WAIT_S)
    res = out["res"]
    assert res.success
    assert not ok
    assert message == ("nothing cancelled: run_step ended before the cancel took effect: "
                       f"{res.message}")
    assert fx.stage.releases == 1 and fx.idles == 0


def test_cancel_gives_up_waiting_after_cancel_wait_s_and_says_the_reply_will_tell(tmp_path):
    fx = Fixture(tmp_path, cancel_wait_s=0.05)
    started, go_on = threading.Event(), threading.Event()
    th, out = in_background(fx, "run_full_tuning", waiting_until(go_on, started, dict))
    assert started.wait(WAIT_S)
    assert fx.session.cancel() == (
        False, "cancel asked, but run_full_tuning has not stopped within 0.05 s; its own "
               "reply (and tuner/progress) will say how it ended")
    go_on.set()
    th.join(WAIT_S)
    assert out["res"].success  # it never looked at the cancel event


def test_a_recorder_that_fails_to_stop_is_logged_and_the_result_still_answered(tmp_path):
    fx = Fixture(tmp_path, bag="/bags/y",
                 stop_error=StageError("service /recorder/stop did not answer within 30.0 s"))
    res = fx.session.run("run_step", response(), lambda: {})
    assert res.success and fx.bags_stopped == ["/bags/y"]
    assert ("error", "recorder stop failed: service /recorder/stop did not answer within "
            "30.0 s") in fx.log.lines
