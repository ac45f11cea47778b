"""The simulator's drive logic without ROS (ballscrew_sim.drive): the realtime mode's
one-sample delay, zero-order hold and watchdog, the lockstep hold, the command stats.

The numbers are the protocol's own (docs/faults.md, "Controller dies"): tick j applies
the answer to sample j-1; `watchdog_samples` ticks after the tick that took the last
fresh command the current is 0 A; a command older than that is never taken.
"""

from __future__ import annotations

import pytest
from ballscrew_sim.drive import RESUMED_AFTER_TICKS, CommandStats, LockstepHold, RealtimeDrive

WATCHDOG = 5


def run(drive: RealtimeDrive, k0: int, n: int, answers: dict[int, float]):
    """Ticks from sample k0 for n samples; before the tick at sample k the command
    answering k arrives if `answers` has it. Returns the ticks."""
    ticks = []
    for k in range(k0, k0 + n):
        if k in answers:
            drive.offer(k, answers[k], k)
        ticks.append(drive.tick(k))
    return ticks


def test_each_tick_applies_the_answer_to_the_sample_before_it():
    d = RealtimeDrive(WATCHDOG)
    ticks = run(d, 0, 4, {k: 0.1 * (k + 1) for k in range(4)})
    assert [t.current_a for t in ticks] == pytest.approx([0.1, 0.2, 0.3, 0.4])
    assert not any(t.missing for t in ticks)
    assert d.taken_at_tick == 4 and d.last_answering == 3


def test_a_missing_answer_holds_the_last_current_and_counts_as_missing():
    d = RealtimeDrive(WATCHDOG)
    ticks = run(d, 0, 4, {0: 1.0, 1: 2.0, 3: 3.0})  # the answer to sample 2 never comes
    assert [t.current_a for t in ticks] == [1.0, 2.0, 2.0, 3.0]
    assert [t.missing for t in ticks] == [False, False, True, False]


def test_the_watchdog_trips_once_watchdog_samples_ticks_after_the_last_command():
    d = RealtimeDrive(WATCHDOG)
    ticks = run(d, 0, 12, {0: 0.5})  # one command, taken at tick 1, then silence
    currents = [t.current_a for t in ticks]
    # tick 1 takes it; ticks 2..5 hold it (4 without); tick 6 is the 5th without: 0 A
    assert currents[:WATCHDOG] == [0.5] * WATCHDOG
    assert currents[WATCHDOG:] == [0.0] * (12 - WATCHDOG)
    assert [i + 1 for i, t in enumerate(ticks) if t.tripped] == [WATCHDOG + 1]
    assert d.since_fresh == 11


def test_a_command_older_than_the_watchdog_is_never_taken():
    d = RealtimeDrive(WATCHDOG)
    run(d, 0, 1, {0: 0.5})
    ticks = run(d, 1, WATCHDOG + 2, {})
    assert ticks[-1].current_a == 0.0
    k = 1 + WATCHDOG + 2
    d.offer(k - WATCHDOG, 1.0, k)  # answers a sample WATCHDOG back: stale
    t = d.tick(k)
    assert t.current_a == 0.0 and not t.tripped and d.last_answering == 0
    d.offer(k - WATCHDOG + 1, 1.0, k)  # one sample younger: fresh, late but taken
    assert d.tick(k).current_a == 1.0


def test_the_same_command_is_fresh_once():
    d = RealtimeDrive(WATCHDOG)
    d.offer(0, 0.5, 0)
    first = d.tick(0)
    again = [d.tick(k) for k in range(1, WATCHDOG + 1)]  # nothing newer arrives
    assert first.current_a == 0.5 and again[-1].current_a == 0.0 and again[-1].tripped


def test_offer_says_late_when_the_tick_that_needed_it_has_passed():
    d = RealtimeDrive(WATCHDOG)
    assert d.offer(7, 0.1, 7)
    assert not d.offer(6, 0.1, 7)


def test_a_command_stream_is_reported_when_it_starts_and_when_it_resumes():
    d = RealtimeDrive(WATCHDOG)
    ticks = run(d, 0, 3, {0: 0.1, 1: 0.1, 2: 0.1})
    assert [t.stream for t in ticks] == ["started", "", ""]
    silent = run(d, 3, RESUMED_AFTER_TICKS, {})
    assert not any(t.stream for t in silent)
    k = 3 + RESUMED_AFTER_TICKS
    back = run(d, k, 2, {k: 0.2, k + 1: 0.2})
    assert [t.stream for t in back] == ["resumed", ""]
    assert back[0].without_ticks == RESUMED_AFTER_TICKS


def test_a_short_gap_is_not_reported_as_resumed():
    d = RealtimeDrive(WATCHDOG)
    run(d, 0, 1, {0: 0.1})
    run(d, 1, 100, {})
    assert run(d, 101, 1, {101: 0.1})[0].stream == ""


def test_lockstep_takes_only_the_answer_to_the_newest_sample_while_not_held():
    h = LockstepHold()
    assert h.takes(3, 3) and not h.takes(2, 3) and not h.takes(4, 3)
    h.reset(hold=True)
    assert not h.takes(3, 3)


def test_lockstep_run_until_runs_to_the_index_and_holds_there():
    h = LockstepHold()
    h.reset(hold=True)
    assert h.run_until(10, 10) is None and h.held  # there already: nothing runs
    assert h.run_until(13, 10) is True and not h.held  # was held: sample 10 again
    for k in (11, 12):
        h.stepped(k)
        assert not h.held
    h.stepped(13)
    assert h.held and h.hold_at is None
    assert h.run_until(20, 13) is True
    assert h.run_until(25, 13) is False  # running: a new target replaces the old
    assert h.hold_at == 25


def test_lockstep_release_and_reset_forget_the_target():
    h = LockstepHold()
    assert h.run_until(5, 0) is False
    assert h.release() is False and h.hold_at is None
    h.reset(hold=True)
    assert h.release() is True and not h.held
    h.run_until(9, 0)
    h.reset(hold=False)
    assert h.hold_at is None and not h.held


def test_command_stats_mean_and_max_latency():
    s = CommandStats()
    assert s.mean_latency_s == 0.0
    for lat in (1e-4, 3e-4, 2e-4):
        s.add_latency(lat)
    assert s.latency_n == 3 and s.latency_max_s == 3e-4
    assert s.mean_latency_s == pytest.approx(2e-4)


def test_the_timing_report_gives_the_stage_time_run_per_wall_second_since_the_last():
    s = CommandStats(rate_mark=(100.0, 0))
    s.late = 2
    first = s.timing_fields(5000, 102.0, 2e-4)  # 1 s of stage time in 2 s of wall time
    assert first["real_time_factor"] == pytest.approx(0.5)
    assert first["samples"] == 5000 and first["late_commands"] == 2
    assert s.timing_fields(15000, 103.0, 2e-4)["real_time_factor"] == pytest.approx(2.0)
    assert s.timing_fields(15000, 103.0, 2e-4)["real_time_factor"] == 0.0  # no wall time
