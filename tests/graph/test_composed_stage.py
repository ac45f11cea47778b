"""The composed stage (simulator, controller, recorder in one process, in-process
handoff) against separate processes over DDS: the same lockstep samples, bit for bit, and
what crosses DDS is what outside readers need.

Lockstep is deterministic, so the arrangement must not change a single sample: the same
open-loop run and the same NCTF step, through the tuner, on each arrangement, compared
array for array (and both equal the in-process core: tests/graph/test_graph_tuning.py).
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from graph_helpers import Graph
from nctf_bringup.client import GraphClient
from nctf_msgs.msg import StageState
from nctf_msgs.srv import (
    DesignCompensators,
    RunOpenLoop,
    RunStep,
    StartRecording,
    StopRecording,
)

pytestmark = pytest.mark.slow
SEED = 5


def _experiments(nodes: tuple[str, ...], tmp_path) -> dict[str, np.ndarray]:
    """An open-loop run (NCT loaded), compensator C designed from the paper's KPu, and a
    10 um NCTF step with it, through the tuner, recorded; the arrays returned."""
    with Graph("auto", nodes=nodes, time_mode="lockstep", seed=SEED,
               run_dir=tmp_path / "-".join(nodes)) as g:
        client = GraphClient(g.domain)
        try:
            rec = client.call(StartRecording, "recorder/start", StartRecording.Request(
                bag_path=str(tmp_path / f"bag-{'-'.join(nodes)}")))
            assert rec.success, rec.message
            ol = client.call(RunOpenLoop, "tuner/run_open_loop", RunOpenLoop.Request(
                current_a=1.5, duration_s=0.1, record_s=0.3, load_nct=True))
            assert ol.success, ol.message
            design = client.call(DesignCompensators, "tuner/design_compensators",
                                 DesignCompensators.Request(kpu_a_s_per_mm=2.4,
                                                            margin=0.6, load=True))
            assert design.success, design.message
            step = client.call(RunStep, "tuner/run_step", RunStep.Request(
                relative=True, step_m=10e-6, duration_s=0.2, antiwindup=True,
                compensator="C"))
            assert step.success, step.message
            stop = client.call(StopRecording, "recorder/stop", StopRecording.Request())
            assert stop.success, stop.message
        finally:
            client.close()
    return {"open_loop_position_m": np.asarray(ol.position_m),
            "open_loop_current_a": np.asarray(ol.current_a_curve),
            "nct_error_rate_m_s": np.asarray(ol.nct_error_rate_m_s),
            "step_position_m": np.asarray(step.position_m),
            "step_current_a": np.asarray(step.current_a),
            "recorded": np.asarray([stop.message_count])}


def test_composed_and_separate_stages_give_the_same_lockstep_samples(tmp_path):
    composed = _experiments(("stage", "tuner"), tmp_path)
    separate = _experiments(("sim", "controller", "tuner", "recorder"), tmp_path)
    for name in ("open_loop_position_m", "open_loop_current_a", "nct_error_rate_m_s",
                 "step_position_m", "step_current_a"):
        assert composed[name].size > 20, name  # NCT knots: 65; run samples: 1000s
        assert np.array_equal(composed[name], separate[name]), name
    # the table moved: these are runs, not two empty arrays
    assert np.ptp(composed["open_loop_position_m"]) > 1e-4
    assert abs(composed["step_position_m"][-1] - composed["step_position_m"][0]) > 9e-6


def test_composed_stage_publishes_on_dds_only_to_readers_outside(tmp_path):
    """An outside reader of stage/state (as `ros2 topic echo` is) gets consecutive
    samples of the running loop; the loop's own reader is in-process, so without it the
    stage sends nothing on DDS (its matched count is the outside readers')."""
    with Graph("auto", nodes=("stage",), time_mode="lockstep", run_dir=tmp_path) as g:
        client = GraphClient(g.domain, name="outside_reader")
        try:
            got: list[int] = []
            client.subscribe(StageState, "stage/state", lambda m: got.append(m.sample_index))
            deadline = time.monotonic() + 30.0
            while len(got) < 200 and time.monotonic() < deadline:
                client.executor.spin_once(timeout_sec=0.1)
            assert len(got) >= 200
            assert np.all(np.diff(np.asarray(got)) >= 1)  # in order, none twice
            # the graph still shows the composed nodes' endpoints: the simulator's
            # publisher, the controller's and the recorder's subscriptions, and ours
            # (node names come with the participants' discovery info, a little later)
            want_subs = {"nctf_controller", "nctf_recorder", "outside_reader"}
            while time.monotonic() < deadline + 10.0:
                pubs = {p.node_name for p in
                        client.node.get_publishers_info_by_topic("/stage/state")}
                subs = {s.node_name for s in
                        client.node.get_subscriptions_info_by_topic("/stage/state")}
                if pubs == {"ballscrew_sim"} and want_subs <= subs:
                    break
                client.executor.spin_once(timeout_sec=0.2)
            assert pubs == {"ballscrew_sim"}
            assert want_subs <= subs
        finally:
            client.close()
