"""The tuner's requests as checked arguments (nctf_controller.tuner_requests): a field
left at 0 is the procedure's default, so a service call runs the experiment the full
tuning runs; a value out of range is refused naming the field."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from nctf_controller import experiments as ex
from nctf_controller import tuner_requests as rq
from nctf_controller.design import COMPENSATORS_OMEGA_N_T, MARGIN_OF_SAFETY
from nctf_controller.procedure import ProcedureConfig, step_duration_s

TRAVEL = rq.Travel(0.0, 55e-3, 5e-3)
CFG = ProcedureConfig()


def req(**fields) -> SimpleNamespace:
    return SimpleNamespace(**fields)


def test_zero_fields_are_the_procedures_defaults():
    ol = rq.OpenLoopArgs.of(req(current_a=0.0, duration_s=0.0, record_s=0.0))
    assert (ol.current_a, ol.duration_s, ol.record_s) == (
        CFG.open_loop_current_a, CFG.open_loop_duration_s, CFG.open_loop_record_s)
    trial = rq.TrialArgs.of(req(step_m=0.0, trial_duration_s=0.0, oscillation_threshold_m=0.0))
    assert (trial.step_m, trial.duration_s, trial.threshold_m) == (
        ex.GAIN_TRIAL_STEP_M, ex.GAIN_TRIAL_DURATION_S, ex.OSCILLATION_THRESHOLD_M)
    sc = rq.StaircaseArgs.of(req(step_m=0.0, n_steps=0, dwell_s=0.0), TRAVEL)
    assert (sc.step_m, sc.n_steps, sc.dwell_s) == (
        CFG.staircase_step_m, CFG.staircase_steps, CFG.staircase_dwell_s)
    wu = rq.WarmUpArgs.of(req(amplitude_m=0.0, frequency_hz=0.0, duration_s=0.0,
                              curve_rate_hz=0.0))
    assert (wu.amplitude_m, wu.frequency_hz, wu.duration_s) == (20e-3, 0.6, 40.0)
    d = rq.DesignArgs.of(req(sample_time_s=0.0, kpu_a_s_per_mm=0.0, omega_n_t=[], names=[],
                             margin=0.0, load=False, alpha_per_s=0.0, k_m_per_a_s=0.0),
                         2e-4, last_kpu=2400.0)
    assert d.kpu == 2400.0 and d.omega_n_t == list(COMPENSATORS_OMEGA_N_T)
    assert d.names == ["A", "B", "C"] and d.margin == MARGIN_OF_SAFETY and d.needs_open_loop


def test_a_step_defaults_to_the_procedures_duration_for_its_height():
    s = rq.StepArgs.of(req(relative=True, step_m=10e-9, target_m=0.0, duration_s=0.0,
                           settle_band_m=0.0), TRAVEL)
    assert s.start_m == 5e-3 and s.target_m == pytest.approx(5e-3 + 10e-9)
    assert s.duration_s == step_duration_s(s.target_m - s.start_m) and s.band_m == CFG.band_m


@pytest.mark.parametrize(("make", "field"), [
    (lambda: rq.OpenLoopArgs.of(req(current_a=7.0, duration_s=0.0, record_s=0.0)),
     "current_a"),
    (lambda: rq.OpenLoopArgs.of(req(current_a=0.0, duration_s=0.5, record_s=0.1)),
     "record_s"),
    (lambda: rq.TrialArgs.of(req(step_m=float("nan"), trial_duration_s=0.0,
                                 oscillation_threshold_m=0.0)), "step_m"),
    (lambda: rq.StepArgs.of(req(relative=False, step_m=0.0, target_m=60e-3, duration_s=0.0,
                                settle_band_m=0.0), TRAVEL), "target_m"),
    (lambda: rq.StepArgs.of(req(relative=False, step_m=0.0, target_m=0.0, duration_s=0.0,
                                settle_band_m=0.0), TRAVEL), "travel's lower end"),
    (lambda: rq.StaircaseArgs.of(req(step_m=1e-3, n_steps=100, dwell_s=0.0), TRAVEL),
     "staircase end"),
    (lambda: rq.GainSearchArgs.of(req(kp_min_a_s_per_mm=0.0, kp_max_a_s_per_mm=0.0,
                                      tolerance_a_s_per_mm=0.0, max_iterations=0, step_m=0.0,
                                      trial_duration_s=0.0, oscillation_threshold_m=0.0)),
     "kp_max_a_s_per_mm"),
])
def test_out_of_range_values_are_refused_naming_the_field(make, field):
    with pytest.raises(ValueError, match=field):
        make()


def full(**fields) -> SimpleNamespace:
    base = dict(check_stability_limit=True, run_steps=True, run_resolution_test=True,
                open_loop_current_a=0.0, open_loop_duration_s=0.0, ultimate_gain_step_m=0.0,
                omega_n_t=[], margin=0.0, stability_omega_n_t=[], warm_up_duration_s=0.0,
                step_heights_m=[])
    return req(**{**base, **fields})


def test_full_tuning_is_the_procedure_with_what_the_request_changes():
    assert rq.procedure_config(full(), TRAVEL) == CFG
    cfg = rq.procedure_config(full(margin=0.5, step_heights_m=[1e-6], run_steps=False),
                              TRAVEL)
    assert cfg.margin == 0.5 and cfg.step_heights_m == (1e-6,) and not cfg.steps
    with pytest.raises(ValueError, match="three values"):
        rq.procedure_config(full(omega_n_t=[0.1]), TRAVEL)
    with pytest.raises(ValueError, match="a step's target"):
        rq.procedure_config(full(), rq.Travel(0.0, 10e-3, 5e-3))  # 20 mm cannot fit
