"""Two experiments of the same kind in one bag stay two, and the paper report reads only
the last full tuning's runs. The tuner's stage marks groups through RosStage, built here
on an in-process node with its marker publisher captured (no DDS)."""

from __future__ import annotations

from graph_helpers import in_process_node
from nctf_bringup.paper_report import rows_of_last_tuning
from nctf_controller.ros_stage import RosStage
from rclpy.node import Node


def test_each_experiment_group_gets_its_own_marker_id():
    """Both groups were "run_step-group": the bag reader took the second start for a
    re-sent marker and gave its runs and result to the first."""
    with in_process_node(lambda: Node("tuner_markers")) as node:
        stage = RosStage(node)
        sent = []
        stage.pub_marker.publish = sent.append
        for k in (100, 5000):  # the sim time advanced between the two experiments
            stage._next_index = k
            stage.begin_group("run_step")
            stage.mark_group("run_step", "stop", {}, True)
    ids = [(m.run_id, m.phase) for m in sent]
    assert ids == [("run_step-group-100", "start"), ("run_step-group-100", "stop"),
                   ("run_step-group-5000", "start"), ("run_step-group-5000", "stop")]


def _row(experiment: str, run_id: str, parent: str | None, run: bool = True) -> dict:
    params = {"start_index": 0, "n_samples": 1} if run else {}
    return {"experiment": experiment, "run_id": run_id, "parent": parent,
            "parameters": params}


def test_the_paper_report_reads_the_last_tunings_runs_only():
    rows = [_row("run_full_tuning", "t1", None, run=False),
            _row("ultimate_gain_trial", "u-1", "t1"),
            _row("run_step", "s", None, run=False), _row("step", "step-9", "s"),
            _row("run_full_tuning", "t2", None, run=False),
            _row("ultimate_gain_trial", "u-2", "t2"), _row("step", "step-20", "t2")]
    assert [r["run_id"] for r in rows_of_last_tuning(rows)] == ["u-2", "step-20"]
    no_tuning = [_row("step", "step-9", None)]
    assert rows_of_last_tuning(no_tuning) == no_tuning
