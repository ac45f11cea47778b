"""The plant core against physics and against the paper (issue 3)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from ballscrew_sim.params import StageParams, friction_condition
from ballscrew_sim.plant import FAULT_END_STOP_HIGH, FAULT_END_STOP_LOW, BallscrewPlant
from reference_ode import simulate

T = 2e-4
EXACT_SENSOR = dict(laser_noise_std_m=0.0, laser_resolution_m=0.0, delay_samples=0)


def positions(samples) -> np.ndarray:
    return np.array([s.x_m for s in samples])


def test_open_loop_run_matches_tight_solve_ivp_within_0_1_nm():
    # 2 A for 0.12 s then 0 A: sliding, stopping and sticking all in 0.3 s.
    p = StageParams(**EXACT_SENSOR)
    n = 1500
    cmd = [2.0 if k < 600 else 0.0 for k in range(n)]
    plant = BallscrewPlant(p, x0_m=2e-3, warm_up_energy_j=0.0)
    x = positions(plant.run_open_loop(np.array(cmd)))
    x_ref = simulate(p, 2e-3, n, lambda k, _x: cmd[k])
    # Radau at rtol 1e-11 is itself good to a few hundredths of a nm on ~10 mm.
    assert np.max(np.abs(x - x_ref)) < 0.1e-9


def test_closed_loop_p_only_run_matches_tight_solve_ivp_within_0_1_nm():
    p = StageParams(**EXACT_SENSOR)
    kp, alpha, target, n = 1000.0, 505.0, 2e-3 + 1e-6, 1000  # 1 A s/mm, 1 um step
    plant = BallscrewPlant(p, x0_m=2e-3, warm_up_energy_j=0.0)
    xs, prev = [], 2e-3
    for _ in range(n):
        x = plant.sample().laser_m
        plant.step(kp * (alpha * (target - x) - (x - prev) / T))
        xs.append(x)
        prev = x
    xs.append(plant.sample().laser_m)
    memo = {"prev": 2e-3}

    def law(_k: int, x: float) -> float:
        u = kp * (alpha * (target - x) - (x - memo["prev"]) / T)
        memo["prev"] = x
        return u

    x_ref = simulate(p, 2e-3, n, law)
    assert np.max(np.abs(np.array(xs) - x_ref)) < 0.1e-9


@pytest.mark.parametrize(("ur", "tr"), [(2.0, 0.12)])
def test_standard_open_loop_gain_is_within_25_percent_of_paper(ur, tr):
    """Eq. 2 on the documented standard experiment: K = xf/(ur tr), paper 32.3 mm/(A s)."""
    plant = BallscrewPlant(StageParams(), x0_m=2e-3, warm_up_energy_j=0.0)
    n_on = round(tr / T)
    x = positions(plant.run_open_loop(np.r_[np.full(n_on, ur), np.zeros(5000)]))
    k_mm = (x[-1] - x[0]) * 1e3 / (ur * tr)
    assert 0.75 * 32.3 <= k_mm <= 1.25 * 32.3


def test_deceleration_phase_plot_circles_near_origin():
    """After the screw sticks the table overshoots its rest point and rings back (the
    nut spring and the pre-sliding bristles): the remaining error changes sign and the
    velocity reverses, i.e. the phase trajectory circles the origin before settling."""
    plant = BallscrewPlant(StageParams(), x0_m=2e-3, warm_up_energy_j=0.0)
    s = plant.run_open_loop(np.r_[np.full(600, 2.0), np.zeros(5000)])
    x, v = positions(s), np.array([q.v_m_s for q in s])
    e = x[-1] - x
    decel = slice(600, None)
    assert np.any(e[decel] < -50e-9), "no overshoot of the rest point"
    assert np.any(v[decel] < -1e-6), "no velocity reversal"
    # the circling is confined near the origin: within a few micrometres
    after = np.argmax(v[600:] < 0) + 600
    assert np.max(np.abs(e[after:])) < 5e-6


def test_linear_model_without_friction_goes_unstable_far_below_paper_kpu():
    from ballscrew_sim.dynamics import current_to_position_model
    from nctf_controller.design import linear_kpu

    A, B, C = current_to_position_model(StageParams())
    kpu_delay = linear_kpu(A, B, C, T, 505.0, 1) / 1e3  # A s/mm
    kpu_nodelay = linear_kpu(A, B, C, T, 505.0, 0) / 1e3
    # Our analysis gives 0.57 and 0.65 A s/mm; the paper's stage with friction: 2.4.
    assert kpu_delay == pytest.approx(0.57, abs=0.03)
    assert kpu_nodelay == pytest.approx(0.65, abs=0.03)


def test_warm_up_condition_lowers_coulomb_and_viscous_friction():
    cold = StageParams()
    warm = friction_condition(cold, "warm")
    assert warm.viscous_nms_per_rad == pytest.approx(0.76 * cold.viscous_nms_per_rad)
    assert warm.friction.coulomb_nm < cold.friction.coulomb_nm
    with pytest.raises(ValueError, match="unknown friction condition"):
        friction_condition(cold, "lukewarm")
    assert friction_condition(cold, "tfmax_0.138").friction.coulomb_nm == 0.138
    with pytest.raises(ValueError, match="with a decimal point"):
        friction_condition(cold, "tfmax_0_138")  # float() alone would read 138 N m


def test_warm_up_run_warms_the_stage_by_friction_energy():
    """The paper's warm-up (20 mm, 0.6 Hz sine for 40 s): 8 s of that motion, tracked
    by a relay on the true position, must move the friction toward the warm values."""
    plant = BallscrewPlant(StageParams(), x0_m=27.5e-3)
    for k in range(40000):
        ref = 27.5e-3 + 20e-3 * np.sin(2 * np.pi * 0.6 * k * T)
        plant.step(3.0 * np.sign(ref - plant.sample().x_m))
    assert plant.fault == ""
    assert plant.warmth > 0.3
    assert plant.params.viscous_nms_per_rad < 0.95 * 0.00097


def test_sensor_noise_with_motor_off_is_about_5_nm_peak_to_peak():
    """Fig. 16b: motor off, sensor output noise of the same amplitude as the 5 nm
    resolution. Peak-to-peak over 0.2 s windows, averaged over 1 s."""
    plant = BallscrewPlant(StageParams(), seed=3, warm_up_energy_j=0.0)
    laser = np.array([q.laser_m for q in plant.run_open_loop(np.zeros(5000))])
    p2p = [np.ptp(w) for w in laser[:5000].reshape(5, 1000)]
    assert 3.5e-9 <= np.mean(p2p) <= 6.5e-9
    q = 1.24e-9
    assert np.allclose(np.round(laser / q) * q, laser, atol=1e-15, rtol=0)


def test_runs_are_reproducible_for_a_seed_and_differ_between_seeds():
    def run(seed):
        plant = BallscrewPlant(StageParams(), seed=seed)
        return [q.laser_m for q in plant.run_open_loop(np.full(200, 0.5))]

    assert run(1) == run(1)
    assert run(1) != run(2)


@pytest.mark.parametrize(("current", "fault"), [(6.0, FAULT_END_STOP_HIGH),
                                                 (-6.0, FAULT_END_STOP_LOW)])
def test_hitting_an_end_stop_is_a_latched_fault_not_nan(current, fault):
    plant = BallscrewPlant(StageParams(), x0_m=27.5e-3, warm_up_energy_j=0.0)
    samples = plant.run_open_loop(np.full(10000, current))
    assert plant.fault == fault
    assert plant.impact_speed_m_s > 0.01
    assert all(np.isfinite(q.x_m) for q in samples)
    assert 0.0 <= samples[-1].x_m <= 55e-3
    assert samples[-1].current_a == 0.0  # the drive is off while faulted
    plant.reset(10e-3)
    assert plant.fault == "" and plant.sample().x_m == pytest.approx(10e-3)


def test_amplifier_clips_current_and_voltage():
    plant = BallscrewPlant(StageParams(), warm_up_energy_j=0.0)
    plant.step(20.0)
    plant.step(20.0)  # delay of one sample: the first applied is the initial 0 A
    s = plant.sample()
    assert s.current_a == 6.0 and s.saturated
    # at speed the 45 V limit binds: (45 - Ke w)/R < 6 A
    plant.state[1] = 400.0
    plant.step(6.0)
    s = plant.sample()
    assert s.current_a == pytest.approx((45.0 - 0.086 * 400.0) / 2.0, rel=1e-9)
    assert s.saturated


@pytest.mark.parametrize("command_a, saturated", [(6.0, True), (-6.0, True), (5.999, False)])
def test_the_saturated_flag_is_set_at_the_current_limit_not_only_beyond_it(command_a,
                                                                          saturated):
    """A controller clips its own output to exactly 6 A, so a flag raised only when the
    amplifier cuts the command would never show the current-saturated reaching phase."""
    plant = BallscrewPlant(StageParams(), warm_up_energy_j=0.0)
    plant.step(command_a)
    plant.step(command_a)  # delay of one sample
    s = plant.sample()
    assert s.current_a == command_a and s.saturated is saturated


def test_non_finite_command_and_bad_reset_are_refused_with_a_message():
    plant = BallscrewPlant(StageParams())
    with pytest.raises(ValueError, match="not a finite number"):
        plant.step(float("nan"))
    with pytest.raises(ValueError, match="outside the travel range"):
        plant.reset(0.06)


def test_computation_delay_applies_the_command_one_sample_later():
    p0 = BallscrewPlant(dataclasses.replace(StageParams(), delay_samples=0))
    p1 = BallscrewPlant(StageParams())
    p0.step(1.0)
    p1.step(1.0)
    assert p0.sample().current_a == 1.0
    assert p1.sample().current_a == 0.0
    p1.step(0.0)
    assert p1.sample().current_a == 1.0


@pytest.mark.parametrize("changes, named", [
    ({"travel_max_m": 1e300}, "travel range"),
    ({"laser_resolution_m": 5e-324}, "laser_resolution_m"),
    ({"laser_noise_std_m": 1e300}, "laser_noise_std_m"),
])
def test_parameters_that_could_overflow_the_laser_count_are_refused_by_name(changes, named):
    # the noise case is one the simulator's one-sample trial let through (a later draw
    # overflowed the count and killed the node): a plant built without validation shows it
    bad = dataclasses.replace(StageParams(), **changes)
    with pytest.raises(ValueError, match=named):
        bad.validate()
    if "laser_noise_std_m" in changes:
        plant = BallscrewPlant(bad)
        with pytest.raises(OverflowError):
            for _ in range(100):  # |a unit normal draw| > 0.22 overflows: 83% each
                plant.step(0.0)
                plant.sample()
    assert dataclasses.replace(StageParams(), **EXACT_SENSOR).validate()  # 0: unquantised
