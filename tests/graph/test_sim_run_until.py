"""stage/run_until on a realtime simulator, in-process: refused with the reason (the
wall clock runs a realtime stage; there is nothing to hold). The lockstep behaviour is
tested through the graph (tests/faults/test_faults_requests.py,
tests/graph/test_graph_tuning.py)."""

from __future__ import annotations

import pytest
from ballscrew_sim.sim_node import SimNode
from graph_helpers import in_process_node
from nctf_msgs.srv import RunUntil


@pytest.fixture
def realtime_sim():
    # the 5 kHz tick loop is main()'s, not started here
    with in_process_node(SimNode, ["--ros-args", "-p", "time_mode:=realtime"]) as node:
        yield node


def test_run_until_is_refused_in_realtime_naming_the_time_mode(realtime_sim):
    assert not realtime_sim.lockstep
    res = realtime_sim._on_run_until(RunUntil.Request(until_index=realtime_sim.k + 100),
                                     RunUntil.Response())
    assert not res.success
    assert "realtime" in res.message and "lockstep" in res.message, res.message
    assert res.sample_index == realtime_sim.k
