"""controller/start_run and the controller's parameters: requests that used to be
accepted and then crash the node or be silently lost. In-process: the node's callbacks
are called directly (stage samples fed as their serialised bytes)."""

from __future__ import annotations

from graph_helpers import in_process_node
from nctf_common.cdr import stage_state
from nctf_controller.controller_node import ControllerNode
from nctf_controller.runs import MAX_RUN_SAMPLES
from nctf_msgs.srv import GetRun, StartRun
from rclpy.parameter import Parameter


def _request(run_id: str, n: int, start: int = 1) -> StartRun.Request:
    return StartRun.Request(run_id=run_id, mode="open_loop", current_a=0.5,
                            current_duration_s=1.0, reference_index=[0], reference_m=[5e-3],
                            n_samples=n, start_index=start)


def _feed(node: ControllerNode, indexes) -> None:
    for k in indexes:
        node._on_state(stage_state(0, 0, k, 5e-3, 0, 0.0, False, False, "", 0))


def test_a_run_too_long_to_record_is_refused_at_arming_not_in_the_sample_path():
    """2^40 samples (a 40 TiB trace) was armed and then raised MemoryError inside the
    stage/state callback when its first sample came, which ends the node."""
    with in_process_node(ControllerNode) as node:
        for n in (2**40, MAX_RUN_SAMPLES + 1):
            res = node._on_start_run(_request("huge", n), StartRun.Response())
            assert not res.success and f"must be in [1, {MAX_RUN_SAMPLES}]" in res.message
        assert node.runs.armed is None
        assert node._on_start_run(_request("fits", 3), StartRun.Response()).success
        _feed(node, range(0, 5))
        got = node._on_get_run(GetRun.Request(run_id="fits"), GetRun.Response())
        assert got.done and got.fault == "" and len(got.position_m) == 3, got.message


def test_a_run_id_reused_for_another_run_is_refused_and_a_retry_is_the_same_run():
    """Reusing "r" for a new run answered "already armed" with success while nothing was
    armed, and get_run gave the old trace as if it were new. The very request sent again
    (in realtime the run may have ended meanwhile) stays a success: run_id makes it
    idempotent."""
    with in_process_node(ControllerNode) as node:
        assert node._on_start_run(_request("r", 2), StartRun.Response()).success
        again = node._on_start_run(_request("r", 2), StartRun.Response())
        assert again.success and "already armed" in again.message
        _feed(node, range(0, 4))
        assert node.runs.run is None and "r" in node.runs.traces
        again = node._on_start_run(_request("r", 2), StartRun.Response())
        assert again.success and node.runs.armed is None  # nothing armed twice
        res = node._on_start_run(_request("r", 2, start=10), StartRun.Response())
        assert not res.success and "armed with another request" in res.message, res.message
        assert node.runs.armed is None


def test_parameters_are_refused_while_a_run_is_armed_or_going_and_taken_after_it():
    """A change during a run was reported as taken, then the run's end restored the set-up
    from before it: ros2 param get said one gain, the loop ran another."""
    with in_process_node(ControllerNode) as node:
        old = node.get_parameter("pid.p").value
        assert node._on_start_run(_request("r", 3), StartRun.Response()).success
        for when in ("armed", "going"):
            (res,) = node.set_parameters([Parameter("pid.p", value=old + 1.0)])
            assert not res.successful and "a run is armed or going" in res.reason, when
            assert node.get_parameter("pid.p").value == old
            _feed(node, [0, 1])  # the run starts at sample 1
        _feed(node, range(2, 5))
        assert node.runs.run is None and node.runs.armed is None
        (res,) = node.set_parameters([Parameter("pid.p", value=old + 1.0)])
        assert res.successful, res.reason
        assert node.get_parameter("pid.p").value == old + 1.0


def test_an_nct_loads_from_a_tuner_result_file_and_a_bad_file_is_refused_by_name(tmp_path):
    """LoadNct.file was documented and always refused ("not supported")."""
    import yaml
    from nctf_controller.nct import Nct
    from nctf_msgs.srv import LoadNct

    nct = Nct.linear(505.0, 1e-3)
    good = tmp_path / "open_loop.yaml"  # as the tuner saves run_open_loop's result
    good.write_text(yaml.safe_dump({"alpha_per_s": 505.0, "nct": nct.to_dict()}))
    bare = tmp_path / "nct.yaml"
    bare.write_text(yaml.safe_dump(nct.to_dict()))
    broken = tmp_path / "broken.yaml"
    broken.write_text("nct: {e_knots: [0.0, 1.0e-3], rate_knots: [0.0]}\n")
    with in_process_node(ControllerNode) as node:
        for path in (good, bare):
            res = node._on_load_nct(LoadNct.Request(file=str(path)), LoadNct.Response())
            assert res.success and res.n_points == 1, res.message
            assert node.nct.to_dict() == nct.to_dict()
        for path, why in ((broken, "lacks ['alpha']"), (tmp_path / "absent.yaml", "cannot read")):
            res = node._on_load_nct(LoadNct.Request(file=str(path)), LoadNct.Response())
            assert not res.success and why in res.message and str(path) in res.message, \
                res.message
        res = node._on_load_nct(LoadNct.Request(), LoadNct.Response())
        assert not res.success and "give the NCT points or a file" in res.message
