"""The controller's run bookkeeping without ROS (nctf_controller.runs.RunBook): one run
armed or going at a time, start_run idempotent by run_id and request, traces kept for
controller/get_run up to a bound, a run armed on a simulator that restarted failed
unstarted."""

from __future__ import annotations

from nctf_controller.runs import MAX_TRACES, RunBook, RunSpec
from nctf_controller.stage import ControlSetup


def spec(run_id: str, n: int = 3, current_a: float = 0.5) -> RunSpec:
    setup = ControlSetup.open_loop(current_a, duration_s=1.0)
    return RunSpec(run_id, setup, [0], [5e-3], n, request=(run_id, n, current_a)).validate()


def run_to_end(book: RunBook, k0: int) -> None:
    run = book.start(k0)
    while not run.done:
        run.record(5e-3, 5e-3, 0.5, 0.5, False, False, "")
    book.finish()


def test_a_run_is_armed_started_at_its_index_and_its_trace_kept():
    book = RunBook()
    ok, msg = book.arm(spec("a"), 100)
    assert ok and msg == "run a armed (3 samples)" and book.busy
    assert not book.due(99) and book.due(100) and book.due(105)
    run_to_end(book, 100)
    assert not book.busy
    trace, going, progress = book.lookup("a")
    assert trace is not None and trace.start_index == 100 and trace.i == 3
    assert not going and progress == 0


def test_start_index_minus_one_starts_at_the_next_sample():
    book = RunBook()
    book.arm(spec("a"), -1)
    assert book.due(0) and book.due(12345)


def test_the_same_request_again_is_the_same_run_in_every_state():
    book = RunBook()
    assert book.arm(spec("a"), 10)[0]
    assert book.arm(spec("a"), 10) == (True, "run a already armed")  # armed
    book.start(10)
    assert book.arm(spec("a"), 10) == (True, "run a already armed")  # going
    assert book.run is not None and book.armed is None  # not armed a second time
    book.finish()
    assert book.arm(spec("a"), 10) == (True, "run a already armed")  # finished
    assert book.armed is None


def test_another_request_under_a_known_run_id_is_refused():
    book = RunBook()
    book.arm(spec("a"), 10)
    ok, msg = book.arm(spec("a", current_a=1.0), 10)
    assert not ok and "was armed with another request" in msg and "new run_id" in msg


def test_a_second_run_while_one_is_armed_or_going_is_refused():
    book = RunBook()
    book.arm(spec("a"), 10)
    assert book.arm(spec("b"), 10) == (False, "run refused: another run is armed or going")
    book.start(10)
    assert not book.arm(spec("b"), 10)[0]
    _, going, progress = book.lookup("a")
    assert going and progress == 0


def test_only_the_last_max_traces_are_kept():
    book = RunBook()
    for i in range(MAX_TRACES + 2):
        book.arm(spec(f"r{i}", n=1), -1)
        run_to_end(book, i)
    assert list(book.traces) == [f"r{i}" for i in range(2, MAX_TRACES + 2)]
    assert book.lookup("r0") == (None, False, 0)


def test_a_failed_armed_run_leaves_a_trace_without_samples_and_its_reason():
    book = RunBook()
    book.arm(spec("a"), 500)
    run = book.fail_armed("simulator restarted")
    assert run.fault == "not started: simulator restarted" and run.i == 0
    assert not book.busy and book.lookup("a")[0] is run


def test_finish_with_a_fault_keeps_what_the_run_has():
    book = RunBook()
    book.arm(spec("a", n=10), 0)
    run = book.start(0)
    run.record(5e-3, 5e-3, 0.5, 0.5, False, False, "")
    book.finish("aborted: controller set idle")
    trace = book.lookup("a")[0]
    assert trace.fault == "aborted: controller set idle" and trace.i == 1


def test_disarm_forgets_an_armed_run_without_a_trace():
    book = RunBook()
    assert book.disarm() == ""
    book.arm(spec("a"), 50)
    assert book.disarm() == "a" and not book.busy and book.lookup("a") == (None, False, 0)
