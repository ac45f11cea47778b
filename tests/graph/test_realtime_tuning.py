"""A tuner experiment in realtime mode on the composed stage: it completes and gives
the lockstep design quantities, because the controller's answer to each sample is
computed inside the simulator's 5 kHz tick (in-process handoff), so the plant sees the
same commands as in lockstep unless a tick itself comes late.

alpha (the NCT's inclination near the origin, from the sub-micrometre part of the
deceleration) is the sensitive one: across two processes, where 16-22% of commands came
late, it ranged from 1.8 to 500 1/s. The bound here is 10% for both alpha and K; on
this machine, loaded by other jobs, both came out equal to lockstep's to 3 digits. Where
samples are missed all the same, the message says how many, and the run still completes.
"""

from __future__ import annotations

import re

import pytest
from ballscrew_sim.plant import BallscrewPlant
from graph_helpers import Graph
from nctf_bringup.client import GraphClient
from nctf_controller import experiments as ex
from nctf_controller.in_process_stage import InProcessStage
from nctf_msgs.srv import RunOpenLoop

pytestmark = pytest.mark.slow

UR_A, TR_S, RECORD_S = 6.0, 0.2, 1.5


def test_open_loop_experiment_in_realtime_completes_and_reports_missed_samples():
    lockstep = ex.open_loop_experiment(InProcessStage(BallscrewPlant()), UR_A, TR_S, RECORD_S)
    with Graph("auto", nodes=("stage", "tuner"), time_mode="realtime") as g:
        client = GraphClient(g.domain)
        try:
            res = client.call(RunOpenLoop, "tuner/run_open_loop", RunOpenLoop.Request(
                current_a=UR_A, duration_s=TR_S, record_s=RECORD_S), 120)
        finally:
            client.close()
        assert all(g.alive().values())
        message = res.message
    assert message.startswith("run_open_loop done in"), message
    k = float(re.search(r"K ([\d.]+) mm/\(A s\)", message)[1]) * 1e-3
    assert res.success and res.k_m_per_a_s == pytest.approx(k, abs=1e-5)
    assert k == pytest.approx(lockstep.K, rel=0.10)
    alpha = float(re.search(r"alpha ([\d.]+) 1/s", message)[1])
    assert alpha == pytest.approx(lockstep.alpha, rel=0.10)
    n = round(RECORD_S / 2e-4)
    missed = re.search(r"the controller missed (\d+) of (\d+) samples", message)
    if missed:  # none missed is possible on a fast machine: then no note
        assert int(missed[2]) == n and 0 < int(missed[1]) < n, message
        assert "use lockstep" in message
    print(f"realtime K {k * 1e3:.2f} mm/(A s) against lockstep {lockstep.K * 1e3:.2f}; "
          f"{message}")
