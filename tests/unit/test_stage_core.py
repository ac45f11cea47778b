"""The stage behind the simulator node, without ROS (ballscrew_sim.stage_core): the
sample index never goes back, a reset is a new index and reset count, parameters reach
the plant at the next reset, and a numerical failure trips the drive until a reset."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest
from ballscrew_sim.node_params import check_changes
from ballscrew_sim.params import StageParams, flat_params
from ballscrew_sim.plant import FAULT_NUMERICAL, BallscrewPlant
from ballscrew_sim.stage_core import StageCore

TABLE1 = flat_params(StageParams())


def core(values: dict | None = None, **kw) -> StageCore:
    vals = {**TABLE1, **(values or {})}
    args = {"seed": 1, "warm_up_energy_j": 300.0, "condition": "cold",
            "initial_position_m": 10e-3, **kw}
    return StageCore(lambda: vals, **args)


def test_a_sample_reads_the_table_where_it_was_put():
    c = core()
    s, (laser_m, enc, current_a, saturated, fault, name) = c.sample()
    assert c.k == 0 and c.resets == 0
    assert laser_m == pytest.approx(10e-3, abs=2e-9)  # the laser's noise and 1 nm count
    assert current_a == 0.0 and not saturated and not fault and name == ""
    assert s.x_m == pytest.approx(10e-3, abs=1e-12)


def test_a_step_moves_to_the_next_index_and_a_reset_to_a_fresh_one_with_a_new_count():
    c = core()
    for _ in range(100):
        assert c.advance(1.0) == ""
    assert c.k == 100 and c.sample()[0].v_m_s > 0.0  # 1 A drives the table forward
    c.reset(20e-3, reset_friction_state=False)
    assert c.k == 101 and c.resets == 1
    s, _ = c.sample()
    assert s.x_m == pytest.approx(20e-3, abs=1e-12) and s.v_m_s == 0.0


def test_changed_parameters_take_effect_at_the_next_reset_keeping_the_warmth():
    values = dict(TABLE1)  # what the node's parameters hold
    c = StageCore(lambda: values, seed=1, warm_up_energy_j=300.0, condition="cold",
                  initial_position_m=10e-3)
    c.plant.friction_energy_j = 150.0
    values["table_mass_kg"] = 7.0
    c.parameters_changed()
    assert c.plant.params.table_mass_kg == 3.57  # not before the reset
    c.reset(10e-3, reset_friction_state=False)
    assert c.plant.params.table_mass_kg == 7.0 and c.plant.friction_energy_j == 150.0
    c.parameters_changed()
    c.reset(10e-3, reset_friction_state=True)
    assert c.plant.friction_energy_j == 0.0


def test_a_friction_change_keeps_the_table_where_it_is_on_a_new_plant():
    c = core()
    for _ in range(500):
        c.advance(0.5)
    x = c.sample()[0].x_m
    params = c.set_friction("warm", None)
    assert c.condition == "warm" and c.resets == 1
    assert c.plant.params.friction.coulomb_nm == params.friction.coulomb_nm
    assert params.friction.coulomb_nm < StageParams().friction.coulomb_nm  # warm: lower
    assert c.sample()[0].x_m == pytest.approx(x, abs=1e-12)
    assert c.plant.warm_up_energy_j == 0.0  # a chosen condition is held
    c.set_friction("cold", (0.02, 0.001))
    assert c.plant.params.friction.coulomb_nm == 0.02 and c.plant.warm_up_energy_j == 0.0
    with pytest.raises(ValueError):
        c.set_friction("lukewarm", None)
    assert c.condition == "cold" and c.resets == 2  # refused: nothing changed


def test_a_numerical_failure_trips_the_drive_until_a_reset():
    c = core()
    # a plant the parameter checks would refuse, as extreme values that got past them
    c.plant = BallscrewPlant(replace(StageParams(), laser_noise_std_m=1e300))
    failure = ""
    for _ in range(100):  # 83% of draws overflow the count: a failure within a few samples
        failure = c.advance(0.0)
        if failure:
            break
    assert f"the plant failed at sample {c.k}" in failure and "stage/reset" in failure
    s, (laser_m, _, current_a, _, fault, name) = c.sample()
    assert s is None and fault and name == FAULT_NUMERICAL and current_a == 0.0
    k = c.k
    assert c.advance(1.0) == "" and c.k == k + 1  # samples go on, with the last readings
    c.plant = BallscrewPlant(StageParams())
    c.reset(10e-3, reset_friction_state=False)
    assert not c.failed and c.sample()[0] is not None


@pytest.mark.parametrize(("changes", "reason"), [
    ({"clock_every": 0}, "clock_every must be in"),
    ({"lockstep_resend_s": 0.001}, "lockstep_resend_s must be in"),
    ({"initial_position_m": math.inf}, "initial_position_m must be finite"),
    ({"warm_up_energy_j": -1.0}, "warm_up_energy_j must be finite and >= 0"),
    ({"seed": -1}, "seed must be in"),
    ({"friction_condition": "lukewarm"}, "lukewarm"),
    ({"laser_resolution_m": 1e-300}, "laser_resolution_m"),
])
def test_parameter_changes_that_cannot_run_are_refused_with_the_reason(changes, reason):
    with pytest.raises(ValueError, match=reason):
        check_changes(changes, TABLE1)
    check_changes({"seed": 7, "clock_every": 10, "friction_condition": "warm"}, TABLE1)
