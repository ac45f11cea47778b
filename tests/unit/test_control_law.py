"""ControllerCore: modes, per-sample signals, reset, and validation of configure."""

from __future__ import annotations

import math

import pytest
from nctf_controller.compensator import NctfCompensator
from nctf_controller.control_law import (
    IDLE,
    MODES,
    NCTF,
    OPEN_LOOP,
    P_NCTF,
    PID,
    ControllerCore,
)
from nctf_controller.nct import Nct
from nctf_controller.pid import Pid

T = 2e-4
NCT = Nct.linear(505.0)


def positions(n: int = 50):
    """A wandering measured position (m) and a stepped reference (m)."""
    xs = [1e-3 + 2e-6 * math.sin(0.3 * k) + 1e-7 * k for k in range(n)]
    refs = [1e-3 if k < n // 2 else 1.01e-3 for k in range(n)]
    return xs, refs


def test_modes_are_the_documented_strings():
    assert MODES == ("idle", "open_loop", "p_nctf", "nctf", "pid")


def test_idle_outputs_zero():
    core = ControllerCore(T)
    assert core.mode == IDLE
    assert core.step(1e-3, 2e-3) == 0.0


def test_open_loop_holds_current_for_the_sample_count_then_zero():
    core = ControllerCore(T)
    core.configure(OPEN_LOOP, current_a=2.0, duration_s=1e-3)  # 5 samples
    out = [core.step(0.0, 0.0) for _ in range(8)]
    assert out == [2.0] * 5 + [0.0] * 3


def test_open_loop_with_infinite_duration_never_stops():
    core = ControllerCore(T)
    core.configure(OPEN_LOOP, current_a=-1.5)
    assert all(core.step(0.0, 0.0) == -1.5 for _ in range(1000))


def test_reset_restarts_the_open_loop_count():
    core = ControllerCore(T)
    core.configure(OPEN_LOOP, current_a=1.0, duration_s=2 * T)
    for _ in range(3):
        core.step(0.0, 0.0)
    core.reset(0.0)
    assert [core.step(0.0, 0.0) for _ in range(3)] == [1.0, 1.0, 0.0]


def test_error_rate_is_minus_the_backward_difference_and_ignores_the_reference():
    core = ControllerCore(T)
    core.configure(P_NCTF, nct=NCT, kp=100.0)
    core.reset(1e-3)
    core.step(1e-3 + 4e-9, 1e-3)
    s = core.state()
    assert s.e == pytest.approx(-4e-9, rel=1e-6)
    assert s.e_rate == pytest.approx(-4e-9 / T, rel=1e-6)
    core.step(1e-3 + 4e-9, 5e-3)  # a reference step: no derivative kick
    assert core.state().e_rate == 0.0


def test_reset_prevents_a_spurious_velocity_on_the_first_sample():
    core = ControllerCore(T)
    core.configure(P_NCTF, nct=NCT, kp=100.0)
    core.step(0.0, 0.0)
    core.reset(1e-2)
    assert core.step(1e-2, 1e-2) == 0.0 and core.state().e_rate == 0.0
    no_reset = ControllerCore(T)
    no_reset.configure(P_NCTF, nct=NCT, kp=100.0)
    no_reset.step(0.0, 0.0)
    no_reset.step(1e-2, 1e-2)
    assert no_reset.state().e_rate == pytest.approx(-1e-2 / T)


def test_p_nctf_output_is_kp_times_nct_block_output():
    core = ControllerCore(T)
    core.configure(P_NCTF, nct=NCT, kp=1000.0)
    core.reset(0.0)
    u = core.step(1e-9, 2e-9)  # e = 1 nm, e_rate = -5 um/s
    s = core.state()
    assert s.nct_rate == pytest.approx(-505e-9, rel=1e-6)
    assert s.up == pytest.approx(-5e-6 + 505e-9, rel=1e-6)
    assert u == pytest.approx(1000.0 * s.up, rel=1e-12) and s.u == u and s.ui == 0.0


def test_nctf_mode_matches_a_standalone_compensator_sample_by_sample():
    core = ControllerCore(T)
    core.configure(NCTF, nct=NCT, kp=960.0, ki=3e5, antiwindup=True)
    comp = NctfCompensator(NCT, 960.0, 3e5, T, 6.0, True)
    xs, refs = positions()
    core.reset(xs[0])
    prev = xs[0]
    for x, r in zip(xs, refs, strict=True):
        expected = comp.update(r - x, -(x - prev) / T)
        prev = x
        assert core.step(x, r) == expected
        s = core.state()
        assert (s.up, s.uo, s.ui, s.frozen) == (comp.up, comp.uo, comp.ui, comp.frozen)


def test_nctf_mode_reports_frozen_integrator_when_saturated():
    core = ControllerCore(T)
    core.configure(NCTF, nct=NCT, kp=960.0, ki=3e5)
    core.reset(0.0)
    u = core.step(0.0, 1e-3)  # uo = 960 * 505 * 1e-3 = 485 A, ui = 0: Eq. (6) freezes
    assert u == 6.0 and core.state().frozen


def test_pid_mode_matches_pid_clipped_to_u_max():
    params = {"p": 5e6, "i": 1e7, "d": 2e3, "antiwindup_strategy": "conditional_integration"}
    core = ControllerCore(T)
    core.configure(PID, pid_params=params)
    pid = Pid(**params, u_clamp_max=6.0, u_clamp_min=-6.0)
    xs, refs = positions()
    core.reset(xs[0])
    prev = xs[0]
    for x, r in zip(xs, refs, strict=True):
        expected = pid.compute_command(r - x, -(x - prev) / T, T)
        prev = x
        assert core.step(x, r) == expected
        assert abs(expected) <= 6.0
    assert core.state().ui == pid.i_term_used


def test_configure_resets_the_compensator():
    core = ControllerCore(T)
    core.configure(NCTF, nct=NCT, kp=100.0, ki=1e4)
    core.reset(0.0)
    for _ in range(10):
        core.step(0.0, 1e-6)
    core.configure(NCTF, nct=NCT, kp=100.0, ki=1e4)
    core.step(0.0, 1e-6)
    assert core.state().ui == 0.0


@pytest.mark.parametrize(
    "mode, kwargs, match",
    [
        ("warp", {}, "unknown mode"),
        (NCTF, {}, "needs an NCT"),
        (NCTF, {"nct": NCT, "kp": math.nan}, "kp"),
        (NCTF, {"nct": NCT, "kp": math.inf}, "kp"),
        (NCTF, {"nct": NCT, "kp": -1.0}, "kp"),
        (NCTF, {"nct": NCT, "ki": -1.0}, "ki"),
        (NCTF, {"nct": {"alpha": 505.0}}, "Nct"),
        (NCTF, {"nct": NCT, "antiwindup": "yes"}, "antiwindup"),
        (P_NCTF, {"nct": NCT, "kp": 1.0, "ki": 1.0}, "ki must be 0"),
        (OPEN_LOOP, {"current_a": 6.5}, "exceeds"),
        (OPEN_LOOP, {"current_a": math.nan}, "current_a"),
        (OPEN_LOOP, {"current_a": 1.0, "duration_s": -1.0}, "duration_s"),
        (OPEN_LOOP, {"current_a": 1.0, "duration_s": math.nan}, "duration_s"),
        (PID, {"pid_params": {"p": 1.0, "q": 2.0}}, "pid_params"),
        (PID, {"pid_params": {"antiwindup_strategy": "legacy"}}, "antiwindup_strategy"),
        (PID, {"pid_params": {"u_clamp_max": 10.0}}, "u_max"),
    ],
)
def test_invalid_configuration_is_refused_and_leaves_the_mode_unchanged(mode, kwargs, match):
    core = ControllerCore(T)
    core.configure(OPEN_LOOP, current_a=1.0)
    with pytest.raises(ValueError, match=match):
        core.configure(mode, **kwargs)
    assert core.mode == OPEN_LOOP
    assert core.step(0.0, 0.0) == 1.0


def test_non_finite_measurement_is_refused():
    core = ControllerCore(T)
    with pytest.raises(ValueError, match="non-finite"):
        core.step(math.nan, 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        core.step(0.0, math.inf)


def test_state_before_any_step_is_zero():
    s = ControllerCore(T).state()
    assert (s.mode, s.e, s.e_rate, s.u, s.frozen) == (IDLE, 0.0, 0.0, 0.0, False)


def test_missed_samples_count_as_elapsed_time():
    """A step `periods` sample periods after the last (samples missed in realtime) is the
    same as the last of that many steps with the measurement and reference held."""
    # velocity: a 3 um move over 3 periods is 5 mm/s, not 15
    core = ControllerCore(T)
    core.reset(1e-3)
    core.step(1e-3 + 3e-6, 1e-3, periods=3)
    assert core.state().e_rate == pytest.approx(-3e-6 / (3 * T))
    # integral: one step over 3 periods integrates up as three held steps
    kw = dict(mode=NCTF, nct=NCT, kp=500.0, ki=1e5)
    a, b = ControllerCore(T), ControllerCore(T)
    for c in (a, b):
        c.configure(**kw)
        c.reset(1e-3)
        c.step(1e-3, 1.001e-3)
    a.step(1e-3, 1.001e-3, periods=3)
    for _ in range(3):
        b.step(1e-3, 1.001e-3)
    assert a._comp.integral == pytest.approx(b._comp.integral, rel=1e-12)
    assert a._comp.integral > 0.0
    # open loop: a 5-sample current ends after 5 periods, however they were stepped
    core = ControllerCore(T)
    core.configure(mode=OPEN_LOOP, current_a=1.0, duration_s=5 * T)
    assert [core.step(0.0, 0.0, periods=p) for p in (1, 3, 1, 1)] == [1.0, 1.0, 1.0, 0.0]
    with pytest.raises(ValueError, match="periods must be >= 1"):
        core.step(0.0, 0.0, periods=0)
