"""Issue 5: the tuner drives the stage through the graph and gets what the cores get.

The graph (the composed stage, as graph.py starts it by default, and the tuner) runs in
lockstep on a private domain; the same procedure runs in-process on the same plant and
seed (separate simulator and controller processes give the same samples as the composed
stage: tests/graph/test_composed_stage.py). Lockstep
is deterministic, so the results must be identical, not just close, warm-up heating
included: within an experiment the simulator steps exactly the runs' samples and holds
the stage in between (stage/run_until), as the in-process stage does not step between
runs; before that, the graph's extra stepping between runs heated the stage a little
more and changed later runs (the Fig. 13 time without antiwindup: 956 or 843 ms).
"""

from __future__ import annotations

import math
from dataclasses import asdict

import numpy as np
import pytest
import yaml
from ballscrew_sim.plant import BallscrewPlant
from graph_helpers import Graph
from graph_helpers import graph as graph_mod
from nctf_bringup.client import GraphClient
from nctf_controller import experiments as ex
from nctf_controller.in_process_stage import InProcessStage
from nctf_controller.paper_table import paper_table, summarise
from nctf_controller.procedure import ProcedureConfig, run_procedure
from nctf_msgs.srv import (
    FindUltimateGain,
    ResetStage,
    RunFullTuning,
    RunOpenLoop,
    RunStep,
    SetControllerMode,
)

pytestmark = pytest.mark.slow
SEED = 3


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    # logs in a folder of this module's, kept for a failure's diagnosis
    with Graph("auto", nodes=("stage", "tuner"), time_mode="lockstep", seed=SEED,
               run_dir=tmp_path_factory.mktemp("graph_tuning")) as g:
        client = GraphClient(g.domain)
        try:
            yield g, client
        finally:
            client.close()


@pytest.fixture(scope="module")
def tuned(graph):
    g, client = graph
    try:  # about 5 s of work in lockstep on the composed stage
        res = client.call(RunFullTuning, "tuner/run_full_tuning", RunFullTuning.Request(
            check_stability_limit=False, run_steps=True, run_resolution_test=False,
            step_heights_m=list(STEPS_M)), timeout_s=120.0)
    except TimeoutError as exc:  # what the tuner did meanwhile says which side lost it
        raise TimeoutError(f"{exc}; the tuner's log ends:\n"
                           f"{graph_mod.tail(g.run_dir / 'tuner.log', 8)}") from exc
    assert res.success, res.message
    return res


STEPS_M = (20e-3, 10e-6)
"""Fig. 15 steps of the tuning; before them Fig. 13's two 20 mm steps heat the stage
through many friction steps, and the one without antiwindup is chaotic (a current-
saturated swing whose first entry into +/-10 nm moves by 100 ms with the friction)."""


@pytest.fixture(scope="module")
def offline():
    stage = InProcessStage(BallscrewPlant(seed=SEED))
    cfg = ProcedureConfig(stability_check=False, steps=True, resolution=False,
                          step_heights_m=STEPS_M)
    return stage, run_procedure(stage, cfg)


def test_full_tuning_through_graph_equals_in_process_core(tuned, offline):
    stage, res = offline
    assert tuned.alpha_per_s == res.open_loop.alpha
    assert tuned.k_m_per_a_s == res.open_loop.K
    assert tuned.kpu_a_s_per_mm == res.ultimate.kpu / 1e3
    assert tuned.kp_a_s_per_m == res.compensators[-1].kp
    assert tuned.ki_a_per_m == res.compensators[-1].ki
    assert tuned.chosen_compensator == "C"
    assert math.isclose(tuned.kpu_a_s_per_mm, 2.4, rel_tol=0.25)
    assert list(tuned.step_final_error_m) == [r.metrics.final_error_m
                                             for r in res.fig15.values()]
    assert list(tuned.step_settling_time_s) == [r.metrics.settling_time_s
                                               for r in res.fig15.values()]
    table = yaml.safe_load(tuned.report_yaml)["paper_table"]
    assert table == [asdict(r) for r in paper_table(summarise(res))]
    # the warm-up heating was on and changed friction (it re-derives every 0.005): the
    # runs since the last cold reset (Fig. 13 with antiwindup, Fig. 15) took it to 0.098
    assert stage.plant.warmth > 0.05


def test_lockstep_step_through_graph_matches_in_process_sample_for_sample(graph, tuned,
                                                                          offline):
    """A step of its own (a service call after the tuning; the graph held position in
    between, the in-process stage did not step): the same samples as in-process."""
    _, client = graph
    stage, res = offline
    height = 10e-6
    r = client.call(RunStep, "tuner/run_step", RunStep.Request(
        relative=True, step_m=height, duration_s=0.3, antiwindup=True, compensator="C"))
    assert r.success, r.message
    local = ex.step_test(stage, ex.nctf_setup(res.compensators[-1], res.open_loop.nct),
                         height, 0.3, start_m=5e-3)
    assert np.array_equal(np.asarray(r.position_m), local.record.laser_m)
    assert np.array_equal(np.asarray(r.current_a), local.record.current_a)
    # and it is a good step: settles within +/-10 nm (issue 5)
    assert r.settling_time_s > 0
    assert abs(r.final_error_m) < 10e-9


@pytest.mark.parametrize(("srv", "name", "request_kwargs", "reason"), [
    (RunStep, "tuner/run_step", {"relative": True, "step_m": math.nan}, "step_m"),
    (RunStep, "tuner/run_step", {"relative": False, "target_m": 0.06}, "target_m"),
    (RunStep, "tuner/run_step", {"relative": True, "step_m": 1e-6, "duration_s": -1.0},
     "duration_s"),
    (RunOpenLoop, "tuner/run_open_loop", {"current_a": 7.0}, "current_a"),
    (FindUltimateGain, "tuner/find_ultimate_gain",
     {"kp_min_a_s_per_mm": 0.5, "kp_max_a_s_per_mm": math.inf}, "upper bound"),
    (SetControllerMode, "controller/set_mode", {"mode": "turbo"}, "unknown mode"),
    (ResetStage, "stage/reset", {"position_m": 0.07}, "travel"),
])
def test_bad_requests_are_refused_with_a_reason_and_the_graph_keeps_running(
        graph, tuned, srv, name, request_kwargs, reason):
    g, client = graph
    res = client.call(srv, name, srv.Request(**request_kwargs), 60.0)
    assert not res.success
    assert reason in res.message
    assert all(g.alive().values())
    ok = client.call(ResetStage, "stage/reset", ResetStage.Request(position_m=5e-3))
    assert ok.success


def test_a_refused_mode_change_leaves_the_gains_as_they_were():
    from rcl_interfaces.srv import GetParameters

    with Graph("auto", nodes=("stage",), time_mode="lockstep") as g:
        client = GraphClient(g.domain)
        try:
            res = client.call(SetControllerMode, "controller/set_mode", SetControllerMode.Request(
                mode="nctf", set_gains=True, kp_a_s_per_m=960.0, ki_a_per_m=1.0))
            assert not res.success and "needs an NCT" in res.message
            p = client.call(GetParameters, "/nctf_controller/get_parameters",
                            GetParameters.Request(names=["kp_a_s_per_m"]))
            assert p.values[0].double_value == 0.0
        finally:
            client.close()
