"""Issue 8: a node dies mid-run and the stage never runs away; restarting it recovers.

- controller killed mid-move, realtime: the simulator's watchdog sets 0 A within
  `watchdog_samples` (+1 sample of computation delay) samples of the last command; the
  table stops on friction, far from the end stops; a new controller takes over.
- controller killed, lockstep: the simulator holds (sim time stops, the table does not
  move), reports it on stage/timing, and continues once a controller answers again.
- simulator killed and restarted: the running experiment fails with a message naming
  the simulator; the controller notices the restart; the next experiment works.
- recorder killed with SIGKILL: the bag is readable up to the last complete chunk, the
  damage is reported, and the loss is bounded.
"""

from __future__ import annotations

import contextlib
import re
import time

import pytest
from fault_helpers import (
    ControllerModes,
    StateWatch,
    controller_link_report,
    open_loop_in_background,
    wait_service,
)
from graph_helpers import Graph
from nctf_bringup.bag.reader import BagReader
from nctf_bringup.client import GraphClient
from nctf_msgs.msg import TimingStats
from nctf_msgs.srv import (
    ResetStage,
    RunOpenLoop,
    RunUntil,
    SetControllerMode,
)
from std_srvs.srv import Trigger

pytestmark = pytest.mark.slow
WATCHDOG = 50


class TimingWatch:
    """stage/timing on a participant of its own, held for the whole test (one made at
    the moment of asking must first be discovered). Its queue is one deep, so what waits
    in it while the test is not spinning is the latest report, never a backlog."""

    def __init__(self, domain: int) -> None:
        self.got: list[TimingStats] = []
        self.client = GraphClient(domain, "timing_watch")
        self.client.subscribe(TimingStats, "stage/timing", self.got.append, 1)

    def poll(self, timeout_s: float) -> None:
        self.client.executor.spin_once(timeout_sec=timeout_s)

    def next(self, timeout_s: float = 30.0) -> TimingStats:
        """The next report published after this call began (the queued one, older, is
        taken first and skipped)."""
        n0 = -1
        while n0 != len(self.got):
            n0 = len(self.got)
            self.poll(0.01)
        end = time.monotonic() + timeout_s
        while len(self.got) <= n0:
            assert time.monotonic() < end, f"no stage/timing report in {timeout_s} s"
            self.poll(0.05)
        return self.got[-1]

    def latest(self) -> TimingStats | None:
        """The newest report received so far, after taking what waits (no blocking): for
        conditions checked while another subscription is spun."""
        self.poll(0.0)
        return self.got[-1] if self.got else None

    def close(self) -> None:
        self.client.close()


def replaced(g, watch: StateWatch, cond, what: str, timeout_s: float = 60.0) -> None:
    """Spin until the restarted controller shows `cond`; the failure says which link of
    the loop is missing (controller_link_report)."""
    try:
        watch.spin_until(cond, timeout_s, what)
    except TimeoutError as exc:
        raise AssertionError(f"{exc}: {controller_link_report(g)}") from None


@contextlib.contextmanager
def moving_stage(time_mode: str, **sim_params):
    """The simulator and a controller driving the table open loop at 0.3 A (a move that
    would run into the upper end stop if nobody stopped it), watched from outside:
    yields (graph, client, timing watch, state watch)."""
    with Graph("auto", nodes=("sim", "controller"), time_mode=time_mode,
               sim_params=sim_params) as g:
        client = GraphClient(g.domain)
        timing = TimingWatch(g.domain)
        watch = StateWatch(g.domain)
        try:
            res = client.call(SetControllerMode, "controller/set_mode",
                              SetControllerMode.Request(mode="open_loop", current_a=0.3))
            assert res.success, res.message
            yield g, client, timing, watch
        finally:
            timing.close()
            watch.close()
            client.close()


def test_realtime_controller_killed_mid_move_watchdog_stops_stage_and_restart_resumes():
    with moving_stage("realtime", watchdog_samples=WATCHDOG,
                      initial_position_m=10e-3) as (g, client, timing, watch):
        # the move under way, and this client receiving the controller's commands
        # (its subscription matched: the newest command is known after the kill)
        watch.spin_until(lambda: sum(1 for s in watch.states if s[2] > 0.2) > 250
                         and len(watch.commands) > 100, 30, "the move")
        g.kill("controller")
        t_kill = time.monotonic()
        watch.spin(1.5)
        # On a loaded machine the dead controller's last commands can reach the
        # simulator late (seen: taken 48 ticks after the sample they answer, 1.5 s
        # of wall time after the kill), and this client may not have seen them yet:
        # its KEEP_ALL watch lags too. A command older than watchdog_samples (in
        # samples) is never taken, so the final watchdog trip is the newest in the
        # simulator's log that stays the newest while the stage runs on 1 s of
        # samples past it. (Once, with the simulator starved to ~150 ticks/s, the
        # newest trip 1 s past the newest command this watch had seen was followed by
        # another, 500 ticks later, after the dead one's last command: late by the wall
        # clock, in time by the stage's.)
        newest = max(watch.commands)
        watch.spin_until(lambda: watch.states[-1][0] > newest + 5000, 60,
                         "1 s of samples after the dead controller's last command")

        def final_trip() -> tuple[int, int, int]:
            trips = re.findall(r"0 A at tick (\d+) \(last command, answering sample "
                               r"(-?\d+), taken at tick (-?\d+)\)",
                               g.proc("sim").log.read_text())
            return tuple(int(v) for v in trips[-1])

        trip, seen = final_trip(), None
        while trip != seen:
            seen = trip
            watch.spin_until(lambda t=trip: watch.states[-1][0] > t[0] + 5000, 60,
                             "1 s of samples after the trip")
            trip = final_trip()
        n_trip, last_cmd, taken = trip
        # watchdog_samples ticks after the tick that took the last command, 0 A is
        # commanded; the next sample shows it applied (one sample of computation delay)
        assert n_trip - taken == WATCHDOG, trip
        after = [s for s in watch.states if s[0] > n_trip]
        if after[0][0] == n_trip + 1:
            assert after[0][2] == 0.0, after[:3]
        else:  # this KEEP_ALL watch fell more than stream_depth samples behind the
            # wall-clock-paced stream (seen beside CPU burners) and lost samples
            print(f"the state watch lost samples {n_trip + 1}-{after[0][0] - 1}")
        assert all(s[2] == 0.0 for s in after)
        zero = n_trip + 1
        end = watch.states[-1]
        assert end[4] == "", f"stage fault {end[4]!r}: it ran into a stop"
        assert end[2] == 0.0
        moving = [s for s in watch.states if s[0] > end[0] - 500]
        assert max(s[1] for s in moving) - min(s[1] for s in moving) < 20e-9, \
            "the table still moves 0.9 s after the watchdog"
        assert 10e-3 < end[1] < 50e-3

        # the trip counted on stage/timing; the state watch is spun meanwhile (a fresh
        # clone once got no report in 30 s from timing.next(), which leaves this 5 kHz
        # reliable reader unread for that long)
        watch.spin_until(lambda: (r := timing.latest()) is not None
                         and r.watchdog_trips >= 1, 60,
                         "stage/timing counting the watchdog trip")
        print(f"last command (answering sample {last_cmd}) taken at tick {taken}; 0 A "
              f"applied from sample {zero} ({zero - taken} samples later); table at rest "
              f"at {end[1] * 1e3:.3f} mm; "
              f"{time.monotonic() - t_kill:.1f} s after the kill")
        # a new controller takes over (idle: 0 A) and answers every sample again
        def after_start():
            wait_service(client, SetControllerMode, "controller/set_mode")
            n0, before = len(watch.commands), timing.next()

            def resumed() -> bool:
                # the simulator's word first: samples that got their command on time,
                # or late commands, since the restart (the dead controller gave
                # neither); then this client's own view, which may lag when loaded
                now = timing.latest()
                answered = (now.samples - before.samples) - (
                    now.missing_commands - before.missing_commands) + (
                    now.late_commands - before.late_commands)
                return answered > 1000 or len(watch.commands) - n0 > 1000
            return resumed

        g.restart("controller")
        replaced(g, watch, after_start(), "commands from the new controller")
        assert all(g.alive().values())


def test_lockstep_controller_killed_holds_and_reports_then_restart_resumes():
    with moving_stage("lockstep", lockstep_resend_s=0.2) as (g, _client, timing, watch):
        watch.spin_until(lambda: len(watch.states) > 2000, 30, "2000 samples")
        g.kill("controller")
        # Where it holds is the simulator's own word: while nobody answers it resends
        # the sample and stage/timing every lockstep_resend_s, `samples` standing and
        # `missing_commands` growing. (This client's view may lag by thousands of
        # samples and stall for a reliable retransmission, so it cannot decide that.)
        rep, end = timing.next(), time.monotonic() + 30
        while True:
            last, rep = rep, timing.next()
            if rep.samples == last.samples and rep.missing_commands > last.missing_commands:
                break
            assert time.monotonic() < end, "lockstep never stopped without a controller"
        k_held = rep.samples
        watch.spin(1.0)
        later = timing.next()
        assert later.samples == k_held, "lockstep went on without a controller"
        assert later.missing_commands > rep.missing_commands, "the hold is not reported"
        # every sample up to the held one reaches this client, and none beyond it
        watch.spin_until(lambda: watch.states[-1][0] >= k_held, 60, f"sample {k_held}")
        watch.spin(0.5)
        held = [s for s in watch.states if s[0] >= k_held]
        assert {s[0] for s in held} == {k_held}, "lockstep went on without a controller"
        assert len(held) > 1, "the held sample is not resent"
        assert len({s[1] for s in held}) == 1, "the table moved while held"
        g.restart("controller")
        replaced(g, watch, lambda: watch.states[-1][0] > k_held + 1000,
                 "lockstep resuming with the new controller")
        assert watch.states[-1][4] == ""


def test_simulator_restart_fails_the_running_experiment_clearly_and_the_next_one_works():
    with Graph("auto", nodes=("sim", "controller", "tuner"), time_mode="lockstep") as g:
        client = GraphClient(g.domain)
        try:
            modes = ControllerModes(client)
            th, out = open_loop_in_background(g.domain, record_s=20.0)
            modes.wait("open_loop")  # the run is going
            modes.close()
            g.kill("sim")
            g.restart("sim")
            th.join(timeout=150)
            assert not th.is_alive()
            res = out["res"]
            assert not res.success
            assert "simulator" in res.message, res.message
            print("failed as:", res.message)
            wait_service(client, ResetStage, "stage/reset")
            res = client.call(RunOpenLoop, "tuner/run_open_loop", RunOpenLoop.Request(
                current_a=1.0, duration_s=0.05, record_s=0.3), 120)
            assert res.success, res.message
            assert all(g.alive().values())
            assert "simulator restarted" in g.run_dir.joinpath("controller.log").read_text() \
                or "simulator not answering" in out["res"].message
        finally:
            client.close()


def test_tuner_killed_mid_run_leaves_the_lockstep_stage_held_after_the_run_until_released():
    """The tuner holds a lockstep stage between its runs and lets it go when the
    experiment ends; killed mid-run it cannot: the run finishes, then the stage holds
    (sim time stops) until stage/release, or until a new tuner's experiment ends."""
    with Graph("auto", nodes=("sim", "controller", "tuner"), time_mode="lockstep") as g:
        client = GraphClient(g.domain)

        def index() -> int:
            """The stage's sample index now (run_until to an index passed does nothing)."""
            res = client.call(RunUntil, "stage/run_until", RunUntil.Request(until_index=0))
            assert res.success, res.message
            return res.sample_index

        def wait_moving_past(k: int, what: str) -> None:
            end = time.monotonic() + 60
            while index() <= k + 1000:
                assert time.monotonic() < end, f"the stage did not run on {what}"
                time.sleep(0.2)

        th = None
        try:
            modes = ControllerModes(client)  # before the run: it lasts about 3 s
            th, out = open_loop_in_background(g.domain, record_s=3.0, call_timeout_s=20.0)
            modes.wait("open_loop")  # the run is set up (controller/start_run)
            modes.close()
            # the run's first sample: the one after the tuner's reset (the simulator logs it)
            k_start = int(re.findall(r"sample (\d+) \(held\)",
                                     g.proc("sim").log.read_text())[-1])
            # and going: the tuner's stage/run_until follows start_run, and a controller
            # answering the held stage's resent sample reports open_loop before it
            end = time.monotonic() + 60
            while index() <= k_start + 1:
                assert time.monotonic() < end, "the run's stage/run_until never came"
                time.sleep(0.05)
            g.kill("tuner")
            end, last, still_since = time.monotonic() + 120, -1, time.monotonic()
            while time.monotonic() - still_since < 2.0:
                assert time.monotonic() < end, "the stage never held after the run"
                k = index()
                if k != last:
                    last, still_since = k, time.monotonic()
                time.sleep(0.2)
            assert all(g.alive().values()), g.alive()  # sim and controller
            assert last == k_start + 15000, (k_start, last)
            res = client.call(Trigger, "stage/release", Trigger.Request(), 30)
            assert res.success and "released" in res.message, res.message
            wait_moving_past(last, "after stage/release")
            g.restart("tuner")
            # a new participant: this one still knows the killed tuner's service (no
            # goodbye after SIGKILL), and a request sent on that alone is lost
            fresh = GraphClient(g.domain, "after_tuner_restart")
            try:
                wait_service(fresh, RunOpenLoop, "tuner/run_open_loop")
                res = fresh.call(RunOpenLoop, "tuner/run_open_loop", RunOpenLoop.Request(
                    current_a=1.0, duration_s=0.05, record_s=0.3), 120)
            finally:
                fresh.close()
            assert res.success, res.message
            wait_moving_past(index(), "after the new tuner's experiment (released)")
            print(f"run from sample {k_start}, tuner killed; stage held at {last} (the "
                  "run's 15000 samples) until released")
        finally:
            if th is not None:
                th.join(timeout=60)
            client.close()


def test_recorder_killed_mid_recording_leaves_a_readable_bag_with_bounded_reported_loss(
        tmp_path):
    # The recorder records from its start (bag_path parameter): a recorder/start call
    # into a recorder already flooded by a full-speed lockstep graph can wait a long time.
    bag = tmp_path / "killed"
    params = tmp_path / "recorder.yaml"
    params.write_text(f"nctf_recorder:\n  ros__parameters:\n    bag_path: '{bag}'\n")
    with Graph("auto", nodes=("sim", "controller", "recorder"), time_mode="lockstep",
               params_files=[params]) as g:
        client = GraphClient(g.domain)
        timing = TimingWatch(g.domain)
        try:
            client.call(SetControllerMode, "controller/set_mode",
                        SetControllerMode.Request(mode="open_loop", current_a=0.0))
            time.sleep(5.0)
            k_kill = timing.next().samples
            g.kill("recorder")
            time.sleep(0.5)
            k_after = timing.next().samples  # the stage was at most here at the kill
        finally:
            timing.close()
            client.close()
    r = BagReader(bag)
    assert r.problems, "the damage must be reported"
    ks = [int.from_bytes(m.data[20:28], "little") for m in r.messages(["/stage/state"])]
    assert ks, f"nothing readable: {r.problems}"
    # lockstep resends the waiting sample while no answer comes (the controller starting
    # up): a repeat of the sample just before, not a gap
    ks = [k for i, k in enumerate(ks) if i == 0 or k != ks[i - 1]]
    assert ks == list(range(ks[0], ks[0] + len(ks))), "gaps inside the readable part"
    lost = k_after - ks[-1]  # an upper bound: the kill came before k_after
    assert lost >= 0, f"the bag has sample {ks[-1]}, after the stage's {k_after}"
    # bound: one 1 MiB chunk (~2100 samples of the four per-sample topics) plus what the
    # recorder had not yet taken (its lag) when it died
    print(f"bag readable up to sample {ks[-1]} (recording began at {ks[0]}); killed near "
          f"sample {k_kill}..{k_after}: at most {lost} samples ({lost * 2e-4:.2f} s of "
          f"stage time) lost; problems reported: {r.problems}")
    assert lost < 10000
