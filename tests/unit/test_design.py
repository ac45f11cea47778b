"""Design rules (Eqs. 2-5), compensator family, sampled-data stability and Jury's test."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nctf_controller import design
from nctf_controller.design import (
    closed_loop_matrix,
    closed_loop_spectral_radius,
    design_compensators,
    jury_stable,
    k_from_open_loop,
    kp_a_s_per_mm,
    kp_from_a_s_per_mm,
    linear_kpu,
    linear_zeta_limit,
    macro_loop_char_poly,
    macro_model,
    pi_gains,
    zeta_prac,
)

T = 2e-4
ALPHA = 505.0  # 1/s, the paper's NCT inclination
K_PAPER = 32.3e-3  # m/(A s), the paper's K
KPU_PAPER = 2400.0  # A s/m = 2.4 A s/mm


def fig2b_linear_model():
    """Fig. 2b two-inertia model from Table 1, friction left out (states theta, omega, x, v)."""
    Km, M, J, Csd, Kn, Cn = 0.172, 3.57, 1.81e-4, 0.00097, 8.3e5, 1700.0
    r = 2e-3 / (2 * math.pi)
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-Kn * r * r / J, -(Csd + Cn * r * r) / J, Kn * r / J, Cn * r / J],
            [0.0, 0.0, 0.0, 1.0],
            [Kn * r / M, Cn * r / M, -Kn / M, -Cn / M],
        ]
    )
    B = np.array([[0.0], [Km / J], [0.0], [0.0]])
    C = np.array([[0.0, 0.0, 1.0, 0.0]])
    return A, B, C


# ------------------------------------------------------------------------ Eqs. (2) - (5)


def test_k_from_open_loop_is_xf_over_ur_tr_eq2():
    # 32.3 mm/(A s): e.g. 1 A for 0.38 s gives 12.274 mm
    assert k_from_open_loop(12.274e-3, 1.0, 0.38) == pytest.approx(K_PAPER, rel=1e-12)
    assert k_from_open_loop(-12.274e-3, -1.0, 0.38) == pytest.approx(K_PAPER, rel=1e-12)


@pytest.mark.parametrize("xf, ur, tr", [(1e-3, 0.0, 0.1), (1e-3, 1.0, 0.0), (math.nan, 1, 1)])
def test_k_from_open_loop_refuses_degenerate_runs(xf, ur, tr):
    with pytest.raises(ValueError):
        k_from_open_loop(xf, ur, tr)


def test_pi_gains_follow_eq3():
    # zeta = 10, omega_n = 500 rad/s (omega_n T = 0.1) on the paper's stage
    kp, ki = pi_gains(10.0, 500.0, ALPHA, K_PAPER)
    assert kp == pytest.approx(2 * 10 * 500 / (505 * 0.0323), rel=1e-14)  # 613.064 A s/m
    assert ki == pytest.approx(500**2 / (505 * 0.0323), rel=1e-14)  # 15326.6 A/m
    assert kp == pytest.approx(613.06440, rel=1e-7)
    assert ki == pytest.approx(15326.610, rel=1e-7)


def test_zeta_prac_matches_eq5_numbers():
    # Eq. (5): 2.4 * 505 * 32.3 / (2 omega_n) = 19573.8 / omega_n, the same in SI
    for omega_n in (100.0, 500.0, 2000.0):
        assert zeta_prac(omega_n, KPU_PAPER, ALPHA, K_PAPER) == pytest.approx(
            19573.8 / omega_n, rel=1e-12
        )
    assert zeta_prac(1.0, 2.4, 505.0, 32.3) == pytest.approx(19573.8, rel=1e-12)


def test_zeta_prac_gains_give_back_the_ultimate_gain():
    omega_n = 1234.0
    kp, _ = pi_gains(zeta_prac(omega_n, KPU_PAPER, ALPHA, K_PAPER), omega_n, ALPHA, K_PAPER)
    assert kp == pytest.approx(KPU_PAPER, rel=1e-12)


def test_design_compensators_use_forty_percent_of_zeta_prac():
    comps = design_compensators(KPU_PAPER, ALPHA, K_PAPER, T, (0.1, 0.2, 0.3))
    assert [c.name for c in comps] == ["A", "B", "C"]
    for c, wt in zip(comps, (0.1, 0.2, 0.3), strict=True):
        assert c.omega_n == pytest.approx(wt / T, rel=1e-14)
        assert c.omega_n_T == wt
        assert c.zeta == pytest.approx(0.4 * 19573.8 / c.omega_n, rel=1e-12)
        assert c.kp == pytest.approx(0.4 * KPU_PAPER, rel=1e-12)  # KP fixed along zeta_prac
        assert c.ki == pytest.approx(c.omega_n**2 / (ALPHA * K_PAPER), rel=1e-12)


def test_design_compensators_refuses_mismatched_names_and_bad_margin():
    with pytest.raises(ValueError, match="one name per"):
        design_compensators(KPU_PAPER, ALPHA, K_PAPER, T, (0.1, 0.2))
    with pytest.raises(ValueError, match="margin"):
        design_compensators(KPU_PAPER, ALPHA, K_PAPER, T, (0.1,), margin=1.0, names=("A",))


def test_unit_converters_scale_by_a_thousand():
    assert kp_a_s_per_mm(2400.0) == pytest.approx(2.4)
    assert kp_from_a_s_per_mm(2.4) == pytest.approx(2400.0)
    assert design.k_mm_per_a_s(0.0323) == pytest.approx(32.3)
    assert design.k_from_mm_per_a_s(32.3) == pytest.approx(0.0323)
    assert design.ki_a_per_mm(15326.8) == pytest.approx(15.3268)
    assert design.ki_from_a_per_mm(15.3268) == pytest.approx(15326.8)


# ---------------------------------------------------------------- sampled-data analysis


def test_closed_loop_matrix_has_the_documented_size():
    A, B, C = macro_model(ALPHA, K_PAPER)
    assert closed_loop_matrix(A, B, C, T, 100.0, 0.0, ALPHA, 0).shape == (3, 3)
    assert closed_loop_matrix(A, B, C, T, 100.0, 1e4, ALPHA, 0).shape == (4, 4)
    assert closed_loop_matrix(A, B, C, T, 100.0, 1e4, ALPHA, 1).shape == (5, 5)


def test_zoh_macro_model_matches_the_closed_form_pulse_transfer_function():
    # Independent check of the discretisation: the transfer function of (Ad, Bd, C)
    # at a test point equals the closed-form ZOH pulse transfer function.
    A, B, C = macro_model(ALPHA, K_PAPER)
    Ad, Bd = design._zoh(A, B, T)
    z = 0.3 + 0.8j
    g_ss = (C @ np.linalg.solve(z * np.eye(2) - Ad, Bd))[0, 0]
    p = math.exp(-ALPHA * T)
    b1, b0 = ALPHA * T - 1 + p, 1 - p - ALPHA * T * p
    g_tf = K_PAPER / ALPHA * (b1 * z + b0) / ((z - 1) * (z - p))
    assert g_ss == pytest.approx(g_tf, rel=1e-10)


def test_p_only_loop_is_stable_for_small_gain_and_unstable_for_large():
    A, B, C = macro_model(ALPHA, K_PAPER)
    assert closed_loop_spectral_radius(A, B, C, T, 50.0, 0.0, ALPHA, 1) < 1.0
    assert closed_loop_spectral_radius(A, B, C, T, 5000.0, 0.0, ALPHA, 1) > 1.0


def test_linear_kpu_of_fig2b_model_matches_the_notes():
    # Notes: 0.57 A s/mm with one sample of delay, 0.65 with none (Fig. 2b, no friction)
    A, B, C = fig2b_linear_model()
    kpu1 = kp_a_s_per_mm(linear_kpu(A, B, C, T, ALPHA, 1))
    kpu0 = kp_a_s_per_mm(linear_kpu(A, B, C, T, ALPHA, 0))
    assert kpu1 == pytest.approx(0.57, abs=0.005)  # the notes give two digits
    assert kpu0 == pytest.approx(0.65, abs=0.005)


def test_linear_kpu_is_the_crossing_of_spectral_radius_one():
    A, B, C = fig2b_linear_model()
    kpu = linear_kpu(A, B, C, T, ALPHA, 1)
    assert closed_loop_spectral_radius(A, B, C, T, kpu * (1 - 1e-6), 0.0, ALPHA, 1) < 1.0
    assert closed_loop_spectral_radius(A, B, C, T, kpu * (1 + 1e-6), 0.0, ALPHA, 1) > 1.0


def test_linear_kpu_raises_when_range_too_small_to_find_the_limit():
    A, B, C = macro_model(ALPHA, K_PAPER)
    with pytest.raises(ValueError, match="still stable"):
        linear_kpu(A, B, C, T, ALPHA, 1, kp_range=(1.0, 10.0))


def test_linear_zeta_limit_gains_sit_on_the_stability_boundary():
    A, B, C = macro_model(ALPHA, K_PAPER)
    wt = 0.1
    z = linear_zeta_limit(A, B, C, T, ALPHA, K_PAPER, wt, 1)
    for factor, stable in ((1 - 1e-6, True), (1 + 1e-6, False)):
        kp, ki = pi_gains(z * factor, wt / T, ALPHA, K_PAPER)
        assert (closed_loop_spectral_radius(A, B, C, T, kp, ki, ALPHA, 1) < 1.0) is stable


@pytest.mark.parametrize("delay", [0, 1])
@pytest.mark.parametrize("wt", [0.02, 0.1, 0.25])
def test_linear_zeta_limit_hardly_depends_on_alpha_t_with_the_macro_model(delay, wt):
    # Fig. 8's claim: alpha T from 0.01 to 0.5 moves the limit by a few percent only
    limits = [
        linear_zeta_limit(*macro_model(a, K_PAPER), T, a, K_PAPER, wt, delay)
        for a in (50.0, 505.0, 2500.0)
    ]
    assert max(limits) / min(limits) < 1.1


def test_linear_zeta_limit_falls_as_omega_n_t_grows():
    A, B, C = macro_model(ALPHA, K_PAPER)
    limits = [linear_zeta_limit(A, B, C, T, ALPHA, K_PAPER, wt, 0) for wt in (0.02, 0.1, 0.4)]
    assert limits[0] > limits[1] > limits[2]


def test_linear_zeta_limit_is_nan_when_no_zeta_is_stable():
    # omega_n T = 0.4 with one sample of delay: the integral alone destabilises the loop
    A, B, C = macro_model(ALPHA, K_PAPER)
    assert math.isnan(linear_zeta_limit(A, B, C, T, ALPHA, K_PAPER, 0.4, 1))


def test_delay_must_be_zero_or_one():
    A, B, C = macro_model(ALPHA, K_PAPER)
    with pytest.raises(ValueError, match="delay_samples"):
        closed_loop_spectral_radius(A, B, C, T, 1.0, 0.0, ALPHA, 2)


# ------------------------------------------------------------------------------- Jury


@pytest.mark.parametrize(
    "roots, stable",
    [
        ([0.5, -0.5], True),
        ([1.1], False),
        ([0.9, 0.9j, -0.9j], True),
        ([0.2, 0.99 * np.exp(2j), 0.99 * np.exp(-2j)], True),
        ([0.2, 1.01 * np.exp(2j), 1.01 * np.exp(-2j)], False),
        ([-1.2, 0.1], False),
        ([0.0, 0.0, 0.3], True),
    ],
)
def test_jury_on_polynomials_with_known_roots(roots, stable):
    coeffs = np.real(np.poly(roots))
    assert jury_stable(coeffs) is stable
    assert jury_stable(-3.0 * coeffs) is stable  # scaling, including sign, is irrelevant


def test_jury_counts_a_root_on_the_unit_circle_as_not_stable():
    assert jury_stable([1.0, 0.0, 1.0]) is False  # z^2 + 1
    assert jury_stable([1.0, -1.0]) is False  # z - 1


def test_jury_refuses_zero_leading_coefficient():
    with pytest.raises(ValueError):
        jury_stable([0.0, 1.0, 0.5])


# Roots at least 0.05 from the unit circle: the float coefficients of a polynomial with
# a k-fold root move that root by up to about (eps * coefficient size)^(1/k), for the
# 8-fold roots this strategy can draw (4 pairs at angle 0) about (2e-16 * 1750)^(1/8) =
# 0.03. With a 1e-3 margin hypothesis found (z - 0.99609375)^6: in floats neither test
# can decide it (np.roots puts its largest root at 0.9995, Jury's table said unstable).
@settings(max_examples=300)
@given(
    st.lists(
        st.floats(min_value=0.0, max_value=1.5).filter(lambda m: abs(m - 1.0) > 0.05),
        min_size=1,
        max_size=4,
    ),
    st.lists(st.floats(min_value=0.0, max_value=math.pi), min_size=4, max_size=4),
)
def test_jury_agrees_with_root_magnitudes(mags, angles):
    roots = []
    for m, a in zip(mags, angles, strict=False):
        roots += [m * np.exp(1j * a), m * np.exp(-1j * a)]  # conjugate pairs: real poly
    coeffs = np.real(np.poly(roots))
    assert jury_stable(coeffs) is bool(max(mags) < 1.0)


def test_macro_char_poly_roots_are_the_closed_loop_eigenvalues():
    A, B, C = macro_model(ALPHA, K_PAPER)
    for kp, ki, d in ((300.0, 0.0, 0), (300.0, 1e5, 0), (800.0, 3e5, 1)):
        roots = np.sort_complex(np.roots(macro_loop_char_poly(ALPHA, K_PAPER, T, kp, ki, d)))
        eig = np.sort_complex(np.linalg.eigvals(closed_loop_matrix(A, B, C, T, kp, ki, ALPHA, d)))
        np.testing.assert_allclose(roots, eig, rtol=1e-6, atol=1e-9)  # root-finding accuracy


@pytest.mark.parametrize("delay", [0, 1])
def test_jury_agrees_with_spectral_radius_on_macro_loop_gain_grid(delay):
    A, B, C = macro_model(ALPHA, K_PAPER)
    n_stable = n_unstable = 0
    for kp in np.geomspace(10.0, 3e4, 25):
        for ki in (0.0, *np.geomspace(1e2, 1e8, 13)):
            rho = closed_loop_spectral_radius(A, B, C, T, kp, ki, ALPHA, delay)
            if abs(rho - 1.0) < 1e-9:
                continue  # on the boundary to rounding: either answer is right
            jury = jury_stable(macro_loop_char_poly(ALPHA, K_PAPER, T, kp, ki, delay))
            assert jury is (rho < 1.0), (kp, ki, rho)
            n_stable += jury
            n_unstable += not jury
    assert n_stable > 20 and n_unstable > 20  # the grid straddles the boundary
