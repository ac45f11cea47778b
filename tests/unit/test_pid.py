"""PID against hand-computed values of control_toolbox's compute_command(error, error_dot, dt)."""

from __future__ import annotations

import math

import pytest
from nctf_controller.pid import Pid


def clamped(**gains) -> Pid:
    """A Pid whose command saturates at +-5."""
    return Pid(u_clamp_max=5.0, u_clamp_min=-5.0, **gains)


def test_proportional_and_derivative_terms():
    pid = Pid(p=3.0, d=0.5)
    assert pid.compute_command(2.0, 4.0, 0.1) == pytest.approx(3 * 2 + 0.5 * 4, rel=1e-15)


def test_integral_term_enters_the_command_on_the_next_call():
    pid = Pid(i=2.0)
    assert pid.compute_command(1.0, 0.0, 0.1) == 0.0  # i_term was 0 ...
    assert pid.i_term == pytest.approx(0.2)  # ... then += dt * i * error
    assert pid.compute_command(1.0, 0.0, 0.1) == pytest.approx(0.2)
    assert pid.i_term == pytest.approx(0.4)


def test_command_is_clamped_to_u_clamp():
    pid = Pid(p=10.0, u_clamp_max=5.0, u_clamp_min=-4.0)
    assert pid.compute_command(1.0, 0.0, 0.1) == 5.0
    assert pid.cmd_unsat == 10.0
    assert pid.compute_command(-1.0, 0.0, 0.1) == -4.0


def test_integral_term_is_clamped_to_i_clamp():
    pid = Pid(i=10.0, i_clamp_max=3.0, i_clamp_min=-1.0)
    pid.compute_command(1.0, 0.0, 1.0)
    assert pid.i_term == 3.0
    assert pid.compute_command(1.0, 0.0, 1.0) == 3.0
    for _ in range(3):
        pid.compute_command(-1.0, 0.0, 1.0)
    assert pid.i_term == -1.0


def test_none_strategy_winds_up_while_saturated():
    pid = clamped(p=10.0, i=2.0)
    for _ in range(5):
        pid.compute_command(1.0, 0.0, 0.1)
    assert pid.i_term == pytest.approx(5 * 0.1 * 2.0)


def test_back_calculation_feeds_back_the_saturation_excess():
    pid = clamped(p=10.0, i=2.0, antiwindup_strategy="back_calculation", tracking_time_constant=0.5)
    assert pid.compute_command(1.0, 0.0, 0.1) == 5.0
    # i_term += dt * (i e + (cmd - cmd_unsat) / trc) = 0.1 * (2 - 5 / 0.5)
    assert pid.i_term == pytest.approx(-0.8, rel=1e-12)


def test_back_calculation_without_saturation_is_plain_integration():
    pid = Pid(p=1.0, i=2.0, antiwindup_strategy="back_calculation", tracking_time_constant=0.5)
    pid.compute_command(1.0, 0.0, 0.1)
    assert pid.i_term == pytest.approx(0.2)


def test_back_calculation_default_tracking_time_constant():
    assert Pid(p=10.0, i=2.0, antiwindup_strategy="back_calculation").tracking_time_constant == 5.0
    pid = Pid(p=10.0, i=2.0, d=8.0, antiwindup_strategy="back_calculation")
    assert pid.tracking_time_constant == 2.0  # sqrt(d / i)


def test_back_calculation_with_zero_i_gain_does_not_integrate():
    pid = clamped(p=10.0, antiwindup_strategy="back_calculation", tracking_time_constant=0.5)
    pid.compute_command(1.0, 0.0, 0.1)
    assert pid.i_term == 0.0


def test_conditional_integration_stops_when_saturated_and_error_same_sign_as_command():
    pid = clamped(p=1.0, i=10.0, antiwindup_strategy="conditional_integration")
    pid.compute_command(4.0, 0.0, 0.1)  # cmd_unsat 4: not saturated, i_term = 4
    assert pid.i_term == pytest.approx(4.0)
    assert pid.compute_command(4.0, 0.0, 0.1) == 5.0  # cmd_unsat 8: saturated, same sign
    assert pid.i_term == pytest.approx(4.0)


def test_conditional_integration_integrates_when_saturated_but_error_opposite_sign():
    pid = clamped(p=1.0, i=100.0, antiwindup_strategy="conditional_integration")
    pid.compute_command(1.0, 0.0, 0.1)  # i_term = 10
    assert pid.compute_command(-1.0, 0.0, 0.1) == 5.0  # cmd_unsat = 9, error < 0
    assert pid.i_term == pytest.approx(0.0, abs=1e-12)


def test_no_integration_inside_error_deadband():
    pid = Pid(i=2.0, error_deadband=1e-3)
    pid.compute_command(5e-4, 0.0, 0.1)
    assert pid.i_term == 0.0
    pid.compute_command(2e-3, 0.0, 0.1)
    assert pid.i_term == pytest.approx(4e-4)


def test_zero_dt_returns_previous_command_and_keeps_state():
    pid = Pid(p=1.0, i=1.0)
    pid.compute_command(2.0, 0.0, 0.1)
    i_before = pid.i_term
    assert pid.compute_command(100.0, 0.0, 0.0) == 2.0
    assert pid.i_term == i_before


def test_negative_dt_is_refused():
    with pytest.raises(ValueError, match="negative dt"):
        Pid(p=1.0).compute_command(1.0, 0.0, -0.1)


def test_non_finite_error_gives_nan_without_touching_the_integral():
    pid = Pid(p=1.0, i=1.0)
    pid.compute_command(1.0, 0.0, 0.1)
    assert math.isnan(pid.compute_command(math.nan, 0.0, 0.1))
    assert pid.i_term == pytest.approx(0.1)


def test_reset_can_keep_the_integral_term():
    pid = Pid(i=1.0)
    pid.compute_command(1.0, 0.0, 1.0)
    pid.reset(save_i_term=True)
    assert pid.i_term == 1.0 and pid.cmd == 0.0
    pid.reset()
    assert pid.i_term == 0.0


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"antiwindup_strategy": "legacy"}, "unknown antiwindup_strategy"),
        ({"u_clamp_max": 1.0, "u_clamp_min": 1.0}, "u_clamp_min"),
        ({"u_clamp_max": math.nan}, "u_clamp_min"),
        ({"i_clamp_min": 0.5}, "i_clamp_min"),
        ({"i_clamp_max": -0.5}, "i_clamp_max"),
        ({"p": math.inf}, "finite"),
        ({"antiwindup_strategy": "back_calculation", "tracking_time_constant": -1.0}, "tracking"),
        ({"i": 1.0, "antiwindup_strategy": "back_calculation"}, "default tracking"),
    ],
)
def test_invalid_parameters_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Pid(**kwargs)
