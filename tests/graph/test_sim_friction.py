"""stage/set_friction: only the cold stage warms up as it runs. A warm stage, a Section 6
object or explicit values keep the friction that was asked for (before, they were warmed
by the cold stage's factors on top: a "warm" stage went on to Coulomb x0.76 of Table 1,
past the paper's warm state). In-process: the node's callbacks are called directly."""

from __future__ import annotations

import pytest
from ballscrew_sim.params import WARM_UP_COULOMB_FACTOR, WARM_UP_VISCOUS_FACTOR, StageParams
from ballscrew_sim.sim_node import SimNode
from graph_helpers import in_process_node
from nctf_msgs.srv import ResetStage, SetFrictionCondition
from rclpy.parameter import Parameter

COLD = StageParams()
HEAT_J = 3000.0
"""Friction energy of about three paper warm-ups (each dissipates over a kilojoule)."""


def _friction_after_heat(node: SimNode, **request) -> tuple[float, float, float, float]:
    """(Coulomb, viscous) right after set_friction and after HEAT_J more friction energy."""
    res = node._on_friction(SetFrictionCondition.Request(**request),
                            SetFrictionCondition.Response())
    assert res.success, res.message
    before = (node.plant.params.friction.coulomb_nm, node.plant.params.viscous_nms_per_rad)
    node.plant.friction_energy_j += HEAT_J
    node.plant.step(0.0)  # the plant re-derives its friction from its warm-up state
    return (*before, node.plant.params.friction.coulomb_nm,
            node.plant.params.viscous_nms_per_rad)


@pytest.fixture
def sim():
    with in_process_node(SimNode) as node:
        yield node


def test_the_cold_stage_warms_towards_the_warm_condition(sim):
    tc0, csd0, tc, csd = _friction_after_heat(sim, condition="cold")
    assert (tc0, csd0) == (COLD.friction.coulomb_nm, COLD.viscous_nms_per_rad)
    # 1 - exp(-3000/300) = 0.99995 of the way
    assert tc == pytest.approx(WARM_UP_COULOMB_FACTOR * tc0, rel=1e-4)
    assert csd == pytest.approx(WARM_UP_VISCOUS_FACTOR * csd0, rel=1e-4)


@pytest.mark.parametrize("request_fields, expected", [
    ({"condition": "warm"}, (WARM_UP_COULOMB_FACTOR * COLD.friction.coulomb_nm,
                             WARM_UP_VISCOUS_FACTOR * COLD.viscous_nms_per_rad)),
    ({"condition": "tfmax_0.138"}, (0.138, COLD.viscous_nms_per_rad)),
    ({"condition": "cold", "override_values": True, "tfmax_n_m": 0.03,
      "csd_n_m_s_per_rad": 5e-4}, (0.03, 5e-4)),
], ids=["warm", "section6-object", "explicit-values"])
def test_a_chosen_friction_is_held_however_long_the_stage_runs(sim, request_fields, expected):
    tc0, csd0, tc, csd = _friction_after_heat(sim, **request_fields)
    assert (tc0, csd0) == pytest.approx(expected, rel=1e-12)
    assert (tc, csd) == (tc0, csd0)


def _reset(node: SimNode, cold: bool = False) -> None:
    res = node._on_reset(ResetStage.Request(position_m=10e-3, reset_friction_state=cold),
                         ResetStage.Response())
    assert res.success, res.message


def test_the_friction_condition_parameter_takes_effect_at_the_next_reset(sim):
    """It was validated and reported as set, and then never used."""
    (res,) = sim.set_parameters([Parameter("friction_condition", value="warm")])
    assert res.successful, res.reason
    assert sim.plant.params.friction.coulomb_nm == COLD.friction.coulomb_nm  # not yet
    _reset(sim)
    assert sim.plant.params.friction.coulomb_nm == pytest.approx(
        WARM_UP_COULOMB_FACTOR * COLD.friction.coulomb_nm, rel=1e-12)
    assert sim.plant.warm_up_energy_j == 0.0  # and it holds


def test_a_parameter_change_keeps_explicit_friction_values_and_the_warmth(sim):
    """A new plant for a changed parameter was built from the condition's name alone:
    explicit values were lost, and the stage came back cold whatever the reset asked."""
    _friction_after_heat(sim, condition="cold", override_values=True, tfmax_n_m=0.03,
                         csd_n_m_s_per_rad=5e-4)
    (res,) = sim.set_parameters([Parameter("seed", value=7)])
    assert res.successful, res.reason
    _reset(sim)
    assert (sim.plant.params.friction.coulomb_nm, sim.plant.params.viscous_nms_per_rad) == (
        0.03, 5e-4)
    assert sim.plant.seed == 7
    # the cold stage, heated, then a parameter change: as warm as before unless asked
    _friction_after_heat(sim, condition="cold")
    warmth = sim.plant.warmth
    for value, cold, expected in ((8, False, warmth), (9, True, 0.0)):
        (res,) = sim.set_parameters([Parameter("seed", value=value)])
        assert res.successful, res.reason
        _reset(sim, cold=cold)
        assert sim.plant.seed == value and sim.plant.warmth == expected
