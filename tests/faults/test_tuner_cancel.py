"""tuner/cancel: a long experiment can be stopped, and the CLI stops what it started.

One lockstep graph (simulator, controller, tuner) on its own domain, with an NCT and
compensators made first. Checked, each through the real graph:
- cancel from a plain rclpy client (what `ros2 service call /tuner/cancel
  std_srvs/srv/Trigger` does) during a long run_step and during run_full_tuning: the
  experiment's pending call answers "cancelled" (success false) within seconds, the
  controller's last state is idle, the stage's last samples are at rest at 0 A and then
  held, and the next run_open_loop succeeds;
- cancel with nothing running answers success false, "nothing to cancel";
- Ctrl-C (SIGINT) on scripts/nctf_cli.py during `tune` cancels it: the CLI says so and
  exits 130, and the tuner is free afterwards.
"""

from __future__ import annotations

import re
import signal
import sys
import threading
import time
from collections import Counter

import numpy as np
import pytest
from fault_helpers import StateWatch, designed_graph
from graph_helpers import REPO, REPO_INSTALL, RosProcess
from nctf_bringup.client import GraphClient
from nctf_msgs.msg import ControllerState, Progress
from nctf_msgs.srv import RunFullTuning, RunOpenLoop, RunStep
from std_srvs.srv import Trigger

pytestmark = pytest.mark.slow
CLI = [sys.executable, str(REPO / "scripts" / "nctf_cli.py")]
QUIET_S = 4.0
"""Seconds without a stage sample after which the held stage's last one has arrived:
longer than Fast DDS's 3 s heartbeat period, which paces the repair of a lost datagram."""
TAIL_SAMPLES = 1000
"""The stage samples the watch keeps (KEEP_LAST): 0.2 s at 5 kHz, the last 250 checked."""


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    with designed_graph(tmp_path_factory.mktemp("g")) as graph_and_client:
        yield graph_and_client


def plain_call(domain: int, srv, name: str, request, timeout_s: float = 60.0):
    """One call from a plain rclpy node of its own (as `ros2 service call` makes)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("plain_cancel_client", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    try:
        cli = node.create_client(srv, name)
        assert cli.wait_for_service(timeout_sec=30.0), f"{name} not available"
        future = cli.call_async(request)
        rclpy.spin_until_future_complete(node, future, executor, timeout_sec=timeout_s)
        assert future.done(), f"{name} gave no answer in {timeout_s} s"
        return future.result()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)


class Background:
    """An experiment called from a client of its own in a thread; started() returns once
    the tuner has said "started" for it (discovery alone can take seconds)."""

    def __init__(self, domain: int, srv, name: str, request, timeout_s: float) -> None:
        self.name, self.out, self.answered_at = name, {}, None
        self._started = threading.Event()
        self._th = threading.Thread(target=self._run, args=(domain, srv, request, timeout_s))
        self._th.start()

    def _run(self, domain: int, srv, request, timeout_s: float) -> None:
        c = GraphClient(domain)
        try:
            sub = c.node.create_subscription(Progress, "tuner/progress", self._on_progress, 10)
            end = time.monotonic() + 60
            while sub.get_publisher_count() < 1 and time.monotonic() < end:
                time.sleep(0.05)
            self.out["res"] = c.call(srv, f"tuner/{self.name}", request, timeout_s)
        except TimeoutError as exc:
            self.out["timeout"] = str(exc)
        finally:
            self.answered_at = time.monotonic()
            c.close()

    def _on_progress(self, m: Progress) -> None:
        if m.experiment == self.name and m.message == "started":
            self._started.set()

    def started(self, timeout_s: float = 90.0) -> None:
        assert self._started.wait(timeout_s), f"{self.name} not started: {self.out}"

    def result(self, timeout_s: float):
        self._th.join(timeout=timeout_s)
        assert not self._th.is_alive(), f"{self.name} still waiting after {timeout_s} s"
        assert "res" in self.out, self.out
        return self.out["res"]


class ControllerWatch:
    """controller/state's modes, newest last, from a client of its own."""

    def __init__(self, domain: int) -> None:
        self.client = GraphClient(domain)
        self.modes: list[str] = []
        self.client.node.create_subscription(
            ControllerState, "controller/state", lambda m: self.modes.append(m.mode), 100)

    def spin_until(self, cond, timeout_s: float, what: str) -> None:
        end = time.monotonic() + timeout_s
        while not cond():
            assert time.monotonic() < end, (
                f"{what} not seen within {timeout_s} s; modes seen (count): "
                f"{dict(Counter(self.modes))}, newest last: {self.modes[-3:]}")
            self.client.executor.spin_once(timeout_sec=0.01)

    def close(self) -> None:
        self.client.close()


def assert_at_rest_at_0_a_and_held(watch: StateWatch, message: str) -> None:
    """The stage's last samples: 0 A, the table still (within 1 um over 50 ms) where the
    tuner says, no fault; and then none (lockstep: held). Over UDP a datagram dropped on
    the way to the watch is sent again only after the writer's next heartbeat (Fast DDS:
    every 3 s), so it is read until QUIET_S pass without a sample."""
    end, quiet_since, n = time.monotonic() + 60, time.monotonic(), -1
    while time.monotonic() - quiet_since < QUIET_S:
        assert time.monotonic() < end, "the stage did not hold after the cancel"
        if len(watch.states) != n:
            n, quiet_since = len(watch.states), time.monotonic()
        watch.spin(0.1)
    last = watch.states[-1]
    tail = np.array([s[1] for s in watch.states[-250:]])
    assert last[2] == 0.0 and last[4] == "", f"not at 0 A without fault: {last}"
    assert np.ptp(tail) < 1e-6, f"table still moving: {np.ptp(tail) * 1e9:.0f} nm"
    said_mm = float(re.search(r"at rest at ([-0-9.]+) mm", message).group(1))
    assert abs(last[1] - said_mm * 1e-3) < 1e-6, (last, message)


def cancel_while_running(g, bg: Background, wait_for: str) -> tuple[Trigger.Response, object]:
    """Cancel `bg` once the controller reports mode `wait_for` (a run is going), from a
    plain client; return (cancel's answer, the experiment's answer), checking the stage
    and controller meanwhile."""
    # the stage watch is read only after the cancel: KEEP_LAST, newest TAIL_SAMPLES kept
    watch, ctrl = StateWatch(g.domain, depth=TAIL_SAMPLES), ControllerWatch(g.domain)
    try:
        bg.started()
        try:
            ctrl.spin_until(lambda: wait_for in ctrl.modes, 120, f"controller mode {wait_for}")
        except AssertionError as exc:
            tail = "\n".join(g.newest_log("tuner").splitlines()[-12:])
            raise AssertionError(f"{exc}\nexperiment: {bg.out}\ntuner's last lines:\n{tail}"
                                 ) from None
        asked = time.monotonic()
        answer = plain_call(g.domain, Trigger, "tuner/cancel", Trigger.Request(), 60)
        res = bg.result(60)
        assert bg.answered_at - asked < 15.0, "the cancelled call did not answer within 15 s"
        ctrl.spin_until(lambda: ctrl.modes[-1] == "idle", 30, "controller/state idle")
        assert_at_rest_at_0_a_and_held(watch, res.message)
    finally:
        watch.close()
        ctrl.close()
    return answer, res


def assert_free_for_the_next_call(client) -> None:
    res = client.call(RunOpenLoop, "tuner/run_open_loop", RunOpenLoop.Request(
        current_a=1.0, duration_s=0.05, record_s=0.5), 120)
    assert res.success, res.message


def test_cancel_with_nothing_running_says_so(graph):
    g, _ = graph
    res = plain_call(g.domain, Trigger, "tuner/cancel", Trigger.Request())
    assert not res.success
    assert "nothing to cancel" in res.message, res.message


def test_cancel_stops_a_long_step_at_rest_at_0_a_and_frees_the_tuner(graph):
    g, client = graph
    # 60 s of stage time: about a minute of wall time unless cancelled
    bg = Background(g.domain, RunStep, "run_step", RunStep.Request(
        relative=True, step_m=10e-3, duration_s=60.0), 600)
    answer, res = cancel_while_running(g, bg, "nctf")
    assert answer.success, answer.message
    assert not res.success
    assert res.message.startswith("run_step cancelled (tuner/cancel) during run"), res.message
    assert "controller idle, stage at rest at" in res.message and " 0 A" in res.message
    assert answer.message == res.message
    assert_free_for_the_next_call(client)


def test_cancel_stops_a_full_tuning_and_frees_the_tuner(graph):
    g, client = graph
    bg = Background(g.domain, RunFullTuning, "run_full_tuning", RunFullTuning.Request(
        run_steps=True, run_resolution_test=True), 3600)
    # p_nctf: the ultimate-gain search, the procedure's second experiment
    answer, res = cancel_while_running(g, bg, "p_nctf")
    assert answer.success, answer.message
    assert not res.success and res.message.startswith("run_full_tuning cancelled"), res.message
    assert "stage at rest" in res.message
    assert_free_for_the_next_call(client)


def test_ctrl_c_on_the_cli_cancels_the_experiment_it_started(graph, tmp_path):
    g, client = graph
    log = tmp_path / "cli.log"
    cmd = [*CLI, "--domain-id", str(g.domain), "--install", str(REPO_INSTALL),
           "--run-dir", str(g.run_dir), "tune", "--steps"]
    with RosProcess(cmd, g.env, log, deadline_s=600) as cli:
        end = time.monotonic() + 120
        # any progress line short of 100%: "started", or a later one if the CLI's
        # subscription matched after the first
        while not re.search(r"\[run_full_tuning +\d{1,2}%\]", cli.output()):
            assert cli.proc.poll() is None, cli.output()
            assert time.monotonic() < end, f"the CLI's tune not started: {cli.output()}"
            time.sleep(0.1)
        cli.proc.send_signal(signal.SIGINT)
        code = cli.wait(timeout=90)
    out = cli.output()
    assert code == 130, out
    assert "interrupted: cancelling tuner/run_full_tuning" in out, out
    assert "interrupted, cancelled: run_full_tuning cancelled (tuner/cancel)" in out, out
    # the tuner's own word on the experiment the CLI had started
    assert "run_full_tuning cancelled (tuner/cancel)" in (g.run_dir / "tuner.log").read_text()
    assert_free_for_the_next_call(client)
