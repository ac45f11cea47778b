"""A tuner experiment in realtime mode: it completes, and says how much the controller
missed (a Python controller on a shared machine does not keep up with 5 kHz of wall
time). Before, the first missed sample ended the run as "stage reset mid-run".

The open-loop run's K (Eq. 2) depends on the final displacement, which missed samples
(held for at most a few ms, on a table that comes to rest over ~1 s) hardly change, but
the applied pulse does vary: a late command leaves the last current on for a sample.
Measured on this machine K came out within 4% of lockstep's in seven runs; the test
allows 15%. alpha, from the sub-micrometre circling, is not checked: held samples there
make it meaningless in realtime (1.8 to 500 1/s), which is why the message says so.
"""

from __future__ import annotations

import re

import pytest
from ballscrew_sim.plant import BallscrewPlant
from fault_helpers import tuner_reported
from graph_helpers import Graph
from nctf_bringup.client import GraphClient
from nctf_controller import experiments as ex
from nctf_controller.stage import InProcessStage
from nctf_msgs.srv import RunOpenLoop

pytestmark = pytest.mark.slow

UR_A, TR_S, RECORD_S = 6.0, 0.2, 1.5


def test_open_loop_experiment_in_realtime_completes_and_reports_missed_samples():
    lockstep = ex.open_loop_experiment(InProcessStage(BallscrewPlant()), UR_A, TR_S, RECORD_S)
    with Graph("auto", nodes=("sim", "controller", "tuner"), time_mode="realtime") as g:
        client = GraphClient(g.domain)
        try:
            # A reply can be lost on a loaded machine (docs/faults.md, seen here once in
            # five runs beside two CPU burners, the tuner done in 2.2 s): then the
            # tuner's own final message, from its log, is what it answered.
            res = client.call(RunOpenLoop, "tuner/run_open_loop", RunOpenLoop.Request(
                current_a=UR_A, duration_s=TR_S, record_s=RECORD_S), 120,
                poll=lambda: bool(tuner_reported(g, "run_open_loop")))
        finally:
            client.close()
        assert all(g.alive().values())
        message = res.message if res is not None else tuner_reported(g, "run_open_loop")
    assert message.startswith("run_open_loop done in"), message
    k = float(re.search(r"K ([\d.]+) mm/\(A s\)", message)[1]) * 1e-3
    if res is not None:
        assert res.success and res.k_m_per_a_s == pytest.approx(k, abs=1e-5)
    assert k == pytest.approx(lockstep.K, rel=0.15)
    n = round(RECORD_S / 2e-4)
    missed = re.search(r"the controller missed (\d+) of (\d+) samples", message)
    if missed:  # none missed is possible on a fast machine: then no note
        assert int(missed[2]) == n and 0 < int(missed[1]) < n, message
        assert "use lockstep" in message
    print(f"realtime K {k * 1e3:.2f} mm/(A s) against lockstep {lockstep.K * 1e3:.2f}; "
          f"{message}" + (" (reply lost: from the tuner's log)" if res is None else ""))
