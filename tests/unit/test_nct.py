"""NCT shape, symmetry, continuity, transport, and its construction from an open-loop run."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from nctf_controller.nct import Nct, build_nct, isotonic_increasing

T = 2e-4
A_DEC = 0.081  # m/s^2, Coulomb deceleration of the notes
RING = 0.35e-6  # m, nut-spring overshoot of the notes


def synthetic_run(direction: float = 1.0):
    """Open-loop run with a known answer, sampled at 5 kHz.

    At rest at x0 for 50 samples; constant current 1 A for 250 samples with constant
    acceleration up to V; zero current and a Coulomb deceleration v = sqrt(2 a d) for
    exactly 500 samples, so the table stops on a sample at x_c; then a 77 Hz ring
    (damping ratio 0.1) from x_c = x_rest + RING down to x_rest, starting with zero
    velocity. Energy decays in the ring, so |x - x_rest| <= RING after the stop:
    the circling radius is RING exactly.
    """
    n_pre, n_acc, n_dec, n_ring = 50, 250, 500, 1500
    x0 = 1e-3
    V = A_DEC * n_dec * T
    a1 = V / (n_acc * T)
    k = np.arange(n_pre + n_acc + n_dec + n_ring + 1)
    t = k * T
    x = np.full(k.size, x0)
    v = np.zeros(k.size)
    cur = np.zeros(k.size)
    cur[n_pre : n_pre + n_acc] = 1.0
    ka = k[(k >= n_pre) & (k <= n_pre + n_acc)]
    tau = (ka - n_pre) * T
    x[ka] = x0 + 0.5 * a1 * tau**2
    v[ka] = a1 * tau
    x1 = x0 + 0.5 * a1 * (n_acc * T) ** 2
    kd = k[(k > n_pre + n_acc) & (k <= n_pre + n_acc + n_dec)]
    tau = (kd - n_pre - n_acc) * T
    x[kd] = x1 + V * tau - 0.5 * A_DEC * tau**2
    v[kd] = V - A_DEC * tau
    x_stop = x1 + V * n_dec * T - 0.5 * A_DEC * (n_dec * T) ** 2
    x_rest = x_stop - RING
    kr = k[k > n_pre + n_acc + n_dec]
    tau = (kr - n_pre - n_acc - n_dec) * T
    w = 2 * np.pi * 77.0
    sig = 0.1 * w
    wd = w * math.sqrt(1 - 0.1**2)
    x[kr] = x_rest + RING * np.exp(-sig * tau) * (np.cos(wd * tau) + sig / wd * np.sin(wd * tau))
    v[kr] = -RING * np.exp(-sig * tau) * (sig**2 / wd + wd) * np.sin(wd * tau)
    truth = {"x0": x0, "x_rest": x_rest, "V": V, "ur": 1.0, "tr": n_acc * T}
    return t, direction * x, direction * v, direction * cur, truth


# ----------------------------------------------------------------------------- Nct itself


def example_nct() -> Nct:
    return Nct(np.array([0.0, 1e-6, 1e-5, 1e-4]), np.array([0.0, 5e-4, 2e-3, 5e-3]), 500.0)


def test_rate_interpolates_between_knots_with_sign_opposite_to_error():
    nct = example_nct()
    assert nct.rate(0.5e-6) == pytest.approx(-2.5e-4, rel=1e-12)
    assert nct.rate(5.5e-6) == pytest.approx(-(5e-4 + 1.5e-3 * 0.5), rel=1e-12)
    assert nct.rate(-5.5e-6) == pytest.approx(+(5e-4 + 1.5e-3 * 0.5), rel=1e-12)
    assert nct.rate(1e-5) == pytest.approx(-2e-3, rel=1e-12)
    assert nct.rate(0.0) == 0.0


def test_rate_holds_last_knot_rate_beyond_last_knot():
    nct = example_nct()
    assert nct.rate(1e-4) == -5e-3
    assert nct.rate(0.02) == -5e-3
    assert nct.rate(-0.02) == 5e-3


def test_rate_array_matches_scalar_rate():
    nct = example_nct()
    e = np.linspace(-3e-4, 3e-4, 2001)
    # rounding only: the two paths interpolate in a different order of operations
    np.testing.assert_allclose(nct.rate_array(e), [nct.rate(v) for v in e], rtol=1e-12, atol=0)


def test_linear_nct_is_a_straight_line_of_slope_alpha():
    nct = Nct.linear(505.0)
    for e in (1e-9, 1e-6, 1e-3, 0.05):
        assert nct.rate(e) == pytest.approx(-505.0 * e, rel=1e-12)
        assert nct.rate(-e) == pytest.approx(505.0 * e, rel=1e-12)
    assert nct.alpha == 505.0


def test_to_dict_from_dict_round_trip_is_exact():
    nct = example_nct()
    d = nct.to_dict()
    assert all(isinstance(v, float) for v in d["e_knots"] + d["rate_knots"])
    back = Nct.from_dict(d)
    assert np.array_equal(back.e_knots, nct.e_knots)
    assert np.array_equal(back.rate_knots, nct.rate_knots)
    assert back.alpha == nct.alpha


def test_knot_arrays_are_read_only_copies():
    e = np.array([0.0, 1e-6, 1e-5])
    nct = Nct(e, np.array([0.0, 5e-4, 1e-3]), 500.0)
    e[2] = 1.0
    assert nct.e_knots[2] == 1e-5
    with pytest.raises(ValueError):
        nct.e_knots[1] = 0.0


@pytest.mark.parametrize(
    "e_knots, rate_knots, alpha, match",
    [
        ([0.0, 1e-6], [0.0, 5e-4, 1e-3], 500.0, "equal lengths"),
        ([1e-9, 1e-6], [0.0, 5e-4], 500.0, "origin"),
        ([0.0, 1e-6], [1e-9, 5e-4], 500.0, "origin"),
        ([0.0, 1e-6, 1e-6], [0.0, 5e-4, 6e-4], 500.0, "ascending"),
        ([0.0, 1e-6, 2e-6], [0.0, 5e-4, 4e-4], 500.0, "nondecreasing"),
        ([0.0, 1e-6], [0.0, 5e-4], 400.0, "alpha"),
        ([0.0, 1e-6], [0.0, 5e-4], -500.0, "alpha"),
        ([0.0, math.nan], [0.0, 5e-4], 500.0, "finite"),
    ],
)
def test_invalid_nct_is_refused(e_knots, rate_knots, alpha, match):
    with pytest.raises(ValueError, match=match):
        Nct(np.array(e_knots), np.array(rate_knots), alpha)


def test_from_dict_with_missing_key_is_refused():
    with pytest.raises(ValueError, match="alpha"):
        Nct.from_dict({"e_knots": [0.0, 1.0], "rate_knots": [0.0, 1.0]})


errors = st.floats(min_value=-0.1, max_value=0.1, allow_nan=False)


@given(errors)
def test_rate_is_odd_symmetric(e):
    nct = example_nct()
    assert nct.rate(-e) == -nct.rate(e)


@given(errors, errors)
def test_rate_magnitude_is_nondecreasing_in_error_magnitude(e1, e2):
    nct = example_nct()
    if abs(e1) <= abs(e2):
        assert abs(nct.rate(e1)) <= abs(nct.rate(e2))


@given(errors)
def test_rate_never_has_the_sign_of_the_error(e):
    assert example_nct().rate(e) * e <= 0.0


def test_isotonic_regression_pools_violators_to_their_mean():
    y = np.array([1.0, 3.0, 2.0, 2.0, 5.0, 4.0])
    np.testing.assert_allclose(isotonic_increasing(y), [1.0, 7 / 3, 7 / 3, 7 / 3, 4.5, 4.5])


# ------------------------------------------------------------------------------ build_nct


def test_build_nct_recovers_ur_tr_xf_and_k_of_eq2():
    t, x, v, cur, truth = synthetic_run()
    b = build_nct(t, x, v, cur)
    assert b.ur == 1.0
    assert b.tr == pytest.approx(truth["tr"], rel=1e-12)
    xf = truth["x_rest"] - truth["x0"]
    # the rest window still holds the ring decayed by exp(-13): ~1e-13 m
    assert b.xf == pytest.approx(xf, rel=1e-8)
    assert pytest.approx(xf / (1.0 * truth["tr"]), rel=1e-8) == b.K


def test_build_nct_measures_the_circling_radius_and_joins_at_twice_it():
    t, x, v, cur, _ = synthetic_run()
    b = build_nct(t, x, v, cur)
    assert b.circling_radius == pytest.approx(RING, rel=1e-6)  # rest-window error only
    assert b.e_join == pytest.approx(2 * b.circling_radius, rel=1e-15)


def test_build_nct_alpha_is_measured_rate_at_join_over_join_point():
    t, x, v, cur, _ = synthetic_run()
    b = build_nct(t, x, v, cur)
    # on the approach branch e = d - RING and de/dt magnitude = sqrt(2 a d)
    expected = math.sqrt(2 * A_DEC * (2 * RING + RING)) / (2 * RING)
    # linear interpolation of the sqrt branch between samples 82 nm apart at e_join:
    # |f''| h^2 / 8 is 2e-4 of the rate there
    assert b.alpha == pytest.approx(expected, rel=1e-3)
    assert b.nct.alpha == b.alpha


def test_built_nct_is_straight_inside_join_and_continuous_at_it():
    t, x, v, cur, _ = synthetic_run()
    b = build_nct(t, x, v, cur)
    nct = b.nct
    for frac in (0.01, 0.3, 0.99):
        e = frac * b.e_join
        assert nct.rate(e) == pytest.approx(-b.alpha * e, rel=1e-12)
    eps = 1e-15
    assert nct.rate(b.e_join - eps) == pytest.approx(nct.rate(b.e_join + eps), rel=1e-6)


def test_built_nct_follows_the_measured_branch_outside_join():
    t, x, v, cur, _ = synthetic_run()
    nct = build_nct(t, x, v, cur).nct
    for e in (2e-6, 1e-5, 1e-4, 3e-4):
        exact = math.sqrt(2 * A_DEC * (e + RING))
        # chord error of the geometric knots (64 over 0.7 um..405 um, ratio 1.106):
        # for sqrt-like curves it stays under 0.1 %
        assert -nct.rate(e) == pytest.approx(exact, rel=1e-3)


def test_built_nct_holds_the_measured_maximum_rate_beyond_largest_error():
    t, x, v, cur, truth = synthetic_run()
    b = build_nct(t, x, v, cur)
    assert b.nct.rate_max == pytest.approx(truth["V"], rel=1e-12)
    assert b.nct.rate(10 * b.nct.e_max) == -b.nct.rate_max
    assert b.nct.e_max == pytest.approx(float(np.max(b.e)), rel=1e-12)


def test_build_nct_phase_plane_arrays_start_at_the_velocity_peak():
    t, x, v, cur, truth = synthetic_run()
    b = build_nct(t, x, v, cur)
    assert b.rate[0] == pytest.approx(-truth["V"], rel=1e-12)
    assert b.e.size == b.rate.size
    assert b.e[-1] == pytest.approx(0.0, abs=1e-12)  # ends at rest


def test_build_nct_of_a_negative_run_gives_the_same_nct_and_negative_xf_ur():
    pos = build_nct(*synthetic_run(+1.0)[:4])
    neg = build_nct(*synthetic_run(-1.0)[:4])
    assert np.array_equal(pos.nct.e_knots, neg.nct.e_knots)
    assert np.array_equal(pos.nct.rate_knots, neg.nct.rate_knots)
    assert neg.ur == -1.0 and neg.xf == -pos.xf and neg.K == pos.K


def test_build_nct_from_quantised_backward_difference_is_still_monotone_and_close():
    t, x, v, cur, _ = synthetic_run()
    rng = np.random.default_rng(7)
    xq = np.round((x + rng.normal(0.0, 1.5e-9, x.size)) / 1.24e-9) * 1.24e-9
    vq = np.diff(xq, prepend=xq[0]) / T  # noise of +-6.2 um/s steps, half a sample lag
    b = build_nct(t, xq, vq, cur)
    assert np.all(np.diff(b.nct.rate_knots) >= 0.0)
    assert b.circling_radius == pytest.approx(RING, abs=5e-9)  # a few sensor counts
    # half a sample of lag is ~2 % of the rate at e_join, the noise averages over the
    # isotonic blocks: 5 % bounds both
    assert b.alpha == pytest.approx(math.sqrt(6 * A_DEC * RING) / (2 * RING), rel=0.05)


def test_build_nct_with_explicit_join_point_uses_it():
    t, x, v, cur, _ = synthetic_run()
    b = build_nct(t, x, v, cur, e_join=0.6e-6)
    assert b.e_join == 0.6e-6
    assert b.alpha == pytest.approx(math.sqrt(2 * A_DEC * 0.95e-6) / 0.6e-6, rel=1e-3)


def test_build_nct_refuses_a_run_without_drive():
    t, x, v, cur, _ = synthetic_run()
    with pytest.raises(ValueError, match="no driven samples"):
        build_nct(t, x, v, np.zeros_like(cur))


def test_build_nct_refuses_two_separate_drive_pulses():
    t, x, v, cur, _ = synthetic_run()
    cur = cur.copy()
    cur[1000] = 1.0
    with pytest.raises(ValueError, match="contiguous"):
        build_nct(t, x, v, cur)


def test_build_nct_refuses_a_join_outside_the_branch():
    t, x, v, cur, _ = synthetic_run()
    with pytest.raises(ValueError, match="e_join"):
        build_nct(t, x, v, cur, e_join=1.0)


def test_build_nct_refuses_a_join_below_the_smallest_measured_error():
    """There the edge rate would be held and alpha = rate / e_join grow without bound
    (a 1 pm join gave alpha near 1e8 1/s before this was refused)."""
    t, x, v, cur, _ = synthetic_run()
    with pytest.raises(ValueError, match=r"e_join 1e-12 m must lie inside the measured"):
        build_nct(t, x, v, cur, e_join=1e-12)


def test_a_nan_error_is_refused_by_name_not_an_index_error():
    with pytest.raises(ValueError, match="NaN error"):
        example_nct().rate(math.nan)


def test_build_nct_refuses_join_factor_below_one():
    t, x, v, cur, _ = synthetic_run()
    with pytest.raises(ValueError, match="join_factor"):
        build_nct(t, x, v, cur, join_factor=0.5)
