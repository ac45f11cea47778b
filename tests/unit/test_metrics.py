"""Step metrics and staircase resolution on synthetic signals with exact answers."""

from __future__ import annotations

import numpy as np
import pytest
from nctf_controller.metrics import staircase_resolution, step_metrics

H = 1e-6  # step height (m)


def overshooting_step(x0: float = 2e-3, h: float = H):
    """Ramp to 1.2 h by t = 1.2 s, straight back to h at t = 2 s, then h with a
    +-3 nm alternating ripple around a 2 nm shortfall (error 2 nm -+ 3 nm). 1000 samples
    at 10 ms, t = 0 .. 9.99 s."""
    t = np.arange(1000) * 0.01
    y = np.where(t <= 1.2, t, 1.2 - 0.2 * (t - 1.2) / 0.8)
    y = np.where(t >= 2.0, 1.0, y)
    x = x0 + h * y
    ripple = np.where(np.arange(1000) % 2 == 0, 3e-9, -3e-9)
    late = t >= 2.0 - 1e-9
    x[late] = x0 + h - np.sign(h) * (2e-9 - ripple[late])
    return t, x


def test_overshoot_rise_time_and_final_error_of_a_known_step():
    t, x = overshooting_step()
    m = step_metrics(t, x, 2e-3, 2e-3 + H)
    assert m.step_m == pytest.approx(H)
    assert m.overshoot == pytest.approx(0.2, rel=1e-9)
    assert m.overshoot_m == pytest.approx(0.2e-6, rel=1e-9)
    assert m.rise_time_s == pytest.approx(0.8, rel=1e-9)  # 10 % at 0.1 s, 90 % at 0.9 s
    assert m.final_error_m == pytest.approx(2e-9 + 3e-9, rel=1e-6)  # last sample is odd


@pytest.mark.parametrize("h", [H, -H])
def test_time_at_the_limit_counts_only_from_the_first_arrival_at_the_target(h):
    t, x = overshooting_step(h=h)
    # the ramp reaches h - 10 nm at t = 0.99 s, so sample 99 (t = 0.99 s) is the first
    # within the band (from the 1 um step's side: 10 nm short or beyond); saturated
    # samples 0-49 (reaching), 120-129 and 500-504
    sat = np.zeros(t.size, dtype=bool)
    sat[:50] = sat[120:130] = sat[500:505] = True
    m = step_metrics(t, x, 2e-3, 2e-3 + h, saturated=sat)
    assert m.limit_after_arrival_s == pytest.approx(15 * 0.01, rel=1e-9)
    sat[98] = True  # one sample short of the band: still reaching
    assert step_metrics(t, x, 2e-3, 2e-3 + h, saturated=sat
                        ).limit_after_arrival_s == pytest.approx(0.15, rel=1e-9)
    sat[99] = True
    assert step_metrics(t, x, 2e-3, 2e-3 + h, saturated=sat
                        ).limit_after_arrival_s == pytest.approx(0.16, rel=1e-9)
    assert step_metrics(t, x, 2e-3, 2e-3 + h).limit_after_arrival_s is None
    with pytest.raises(ValueError, match="one entry per sample"):
        step_metrics(t, x, 2e-3, 2e-3 + h, saturated=sat[:-1])


def test_settling_time_is_first_sample_from_which_the_band_holds():
    t, x = overshooting_step()
    # error on the way down is 0.2 um (2 - t) / 0.8: within 6 nm (ripple max 5 nm) from
    # 2 - t <= 0.024, i.e. the first sample at t = 1.98 s
    m = step_metrics(t, x, 2e-3, 2e-3 + H, band_m=6e-9)
    assert m.settling_time_s == pytest.approx(1.98, rel=1e-9)


def test_steady_state_is_the_last_tenth_of_the_record():
    t, x = overshooting_step()
    m = step_metrics(t, x, 2e-3, 2e-3 + H)
    assert m.steady_window_s == pytest.approx((8.991, 9.99))
    assert m.steady_state_error_m == pytest.approx(2e-9, rel=1e-6)  # 50 + 50 ripple samples
    assert m.steady_state_std_m == pytest.approx(3e-9, rel=1e-6)
    assert m.steady_state_ptp_m == pytest.approx(6e-9, rel=1e-6)


def test_negative_step_gives_the_same_fractions():
    t, x = overshooting_step(x0=5e-3, h=-H)
    m = step_metrics(t, x, 5e-3, 5e-3 - H)
    assert m.step_m == pytest.approx(-H)
    assert m.overshoot == pytest.approx(0.2, rel=1e-9)
    assert m.rise_time_s == pytest.approx(0.8, rel=1e-9)
    assert m.steady_state_error_m == pytest.approx(-2e-9, rel=1e-6)


def test_no_overshoot_is_zero_not_negative():
    t = np.arange(100) * 0.01
    x = H * np.minimum(t / 0.5, 1.0)
    m = step_metrics(t, x, 0.0, H)
    assert m.overshoot == 0.0 and m.overshoot_m == 0.0
    assert m.settling_time_s == pytest.approx(0.5, rel=1e-9)


def test_never_settling_or_never_rising_gives_none():
    t = np.arange(100) * 0.01
    x = 0.5 * H * t  # reaches half the step
    m = step_metrics(t, x, 0.0, H)
    assert m.rise_time_s is None
    assert m.settling_time_s is None


def test_step_metrics_refuses_zero_step_and_bad_arrays():
    t = np.arange(10) * 0.1
    with pytest.raises(ValueError, match="differ"):
        step_metrics(t, np.zeros(10), 1.0, 1.0)
    with pytest.raises(ValueError, match="equal lengths"):
        step_metrics(t, np.zeros(9), 0.0, 1.0)
    with pytest.raises(ValueError, match="ascending"):
        step_metrics(t[::-1], np.zeros(10), 0.0, 1.0)


def staircase(plateaus_m, ripple_m, dwell_n: int = 200, dt: float = 2.0**-10):
    """Each dwell: a large transient in its first half, then plateau +- ripple alternating.

    dt is a power of two so that dwell boundaries and midpoints fall exactly on samples.
    """
    t = np.arange(len(plateaus_m) * dwell_n) * dt
    x = np.empty(t.size)
    alt = np.where(np.arange(dwell_n // 2) % 2 == 0, 1.0, -1.0)
    for i, (p, r) in enumerate(zip(plateaus_m, ripple_m, strict=True)):
        s = i * dwell_n
        x[s : s + dwell_n // 2] = p + 50e-9  # transient: ignored by the second-half rule
        x[s + dwell_n // 2 : s + dwell_n] = p + r * alt
    step_times = [i * dwell_n * dt for i in range(len(plateaus_m))]
    return t, x, step_times


def test_every_5nm_step_resolved_when_plateaus_follow_with_small_ripple():
    levels = [0.0, 5e-9, 10e-9, 15e-9, 20e-9]
    t, x, st = staircase(levels, [1e-9] * 5)
    r = staircase_resolution(t, x, st, levels)
    np.testing.assert_allclose(r.means_m, levels, atol=1e-18)
    np.testing.assert_allclose(r.stds_m, [1e-9] * 5, rtol=1e-6)
    assert r.resolved == (True, True, True, True)
    assert r.fraction_resolved == 1.0
    assert r.smallest_resolved_step_m == pytest.approx(5e-9)


def test_a_step_that_moves_less_than_half_is_not_resolved():
    levels = [0.0, 5e-9, 10e-9, 15e-9, 20e-9]
    t, x, st = staircase([0.0, 5e-9, 6e-9, 15e-9, 20e-9], [1e-9] * 5)
    r = staircase_resolution(t, x, st, levels)
    assert r.resolved == (True, False, True, True)
    assert r.fraction_resolved == 0.75


def test_a_plateau_wider_than_the_step_is_not_resolved():
    levels = [0.0, 5e-9, 10e-9]
    t, x, st = staircase(levels, [1e-9, 3e-9, 2.4e-9])  # 2 sigma = 6 nm > 5; 4.8 nm < 5
    r = staircase_resolution(t, x, st, levels)
    assert r.resolved == (False, True)


def test_moving_the_wrong_way_is_not_resolved():
    levels = [0.0, 5e-9]
    t, x, st = staircase([0.0, -5e-9], [1e-9, 1e-9])
    assert staircase_resolution(t, x, st, levels).resolved == (False,)


def test_smallest_resolved_step_with_mixed_step_sizes():
    levels = [0.0, 10e-9, 15e-9, 17e-9]  # steps 10, 5, 2 nm; 2 sigma = 3 nm
    t, x, st = staircase(levels, [1.5e-9] * 4)
    r = staircase_resolution(t, x, st, levels)
    assert r.resolved == (True, True, False)
    assert r.smallest_resolved_step_m == pytest.approx(5e-9)


def test_start_level_form_equals_listing_the_baseline_dwell():
    levels = [0.0, 5e-9, 10e-9]
    t, x, st = staircase(levels, [1e-9] * 3)
    a = staircase_resolution(t, x, st, levels)
    b = staircase_resolution(t, x, st[1:], levels[1:], start_level=levels[0])
    assert a == b


def test_no_resolved_step_gives_none():
    levels = [0.0, 5e-9]
    t, x, st = staircase([0.0, 0.0], [1e-9, 1e-9])
    r = staircase_resolution(t, x, st, levels)
    assert r.fraction_resolved == 0.0 and r.smallest_resolved_step_m is None


def test_staircase_refuses_mismatched_or_unsorted_inputs():
    t, x, st = staircase([0.0, 5e-9], [1e-9, 1e-9])
    with pytest.raises(ValueError, match="equal numbers"):
        staircase_resolution(t, x, st, [0.0])
    with pytest.raises(ValueError, match="ascending"):
        staircase_resolution(t, x, st[::-1], [0.0, 5e-9])
    with pytest.raises(ValueError, match="equal"):
        staircase_resolution(t, x, st, [0.0, 0.0])
