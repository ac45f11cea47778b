"""tuner/design_compensators takes what it is given: with KPu, alpha and K in the request
it needs no open-loop run (it used to refuse), another sample time is refused rather than
ignored, and a negative KPu is named. In-process: the method is called directly (it does
not touch the stage unless asked to load)."""

from __future__ import annotations

import pytest
from graph_helpers import in_process_node
from nctf_controller.design import design_compensators
from nctf_controller.tuner_node import TunerNode
from nctf_msgs.srv import DesignCompensators


def _design(node: TunerNode, **fields) -> DesignCompensators.Response:
    res = DesignCompensators.Response()
    node.design(DesignCompensators.Request(**fields), res)
    return res


def test_design_from_given_values_needs_no_open_loop_run_and_follows_eq3():
    with in_process_node(TunerNode) as node:
        res = _design(node, kpu_a_s_per_mm=2.4, alpha_per_s=505.0, k_m_per_a_s=0.0323,
                      omega_n_t=[0.02, 0.1, 0.3])
    ref = design_compensators(2400.0, 505.0, 0.0323, 2e-4, [0.02, 0.1, 0.3], 0.6,
                              ["A", "B", "C"])
    assert res.names == ["A", "B", "C"]
    assert list(res.kp_a_s_per_m) == [c.kp for c in ref]
    assert list(res.ki_a_per_m) == [c.ki for c in ref]
    assert res.kp_a_s_per_m[0] == pytest.approx(0.4 * 2400.0, rel=1e-12)  # 40% of KPu


@pytest.mark.parametrize("fields, why", [
    ({"sample_time_s": 1e-4}, "the controller samples at 0.0002 s"),
    ({"kpu_a_s_per_mm": -2.4}, "kpu_a_s_per_mm -2.4 must be > 0"),
    ({"kpu_a_s_per_mm": 2.4, "alpha_per_s": 505.0}, "no NCT yet"),  # K from the run
])
def test_design_refuses_naming_what_is_wrong(fields, why):
    with in_process_node(TunerNode) as node, pytest.raises(ValueError, match=why):
        _design(node, k_m_per_a_s=0.0, **fields)
