"""Fig. 2b two-inertia dynamics: the linear part, its exact discretisation, and the
compiled sample kernel that adds LuGre friction.

State s = [theta, omega, x, v]: screw angle [rad], screw speed [rad/s], table position
[m], table velocity [m/s]; plus the LuGre bristle deflection z [rad].

    J dw/dt = Km i - Csd w - T_fric - r Fn,    M dv/dt = Fn,
    Fn = Kn (r theta - x) + Cn (r w - v)       (screw/nut force on the table [N]).

Integration over one sample T with the current held (zero-order hold): N sub-steps of
h = T/N. In each sub-step the linear part is advanced exactly with the matrix
exponential of its ZOH discretisation (input: net torque), and the friction torque
entering it is the exact average over the sub-step of the LuGre torque with the screw
speed frozen at a midpoint predictor. The bristle equation is linear in z for a frozen
speed, so its exponential update is exact and unconditionally stable however stiff the
bristles are (sigma0 |w| / Tc reaches 1e5 1/s at full speed). The scheme is second
order in h; tests/unit/test_plant.py measures it against solve_ivp.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from scipy.linalg import expm

from .params import StageParams


def linear_matrices(p: StageParams) -> tuple[np.ndarray, np.ndarray]:
    """Continuous state matrix A and torque input column B of the friction-free model.

    The input is the net torque on the screw [N m] (Km i minus nonlinear friction).
    """
    r, J, M = p.screw_ratio_m_per_rad, p.inertia_kgm2, p.table_mass_kg
    Kn, Cn, Csd = p.nut_stiffness_n_per_m, p.nut_damping_ns_per_m, p.viscous_nms_per_rad
    A = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-r * r * Kn / J, -(Csd + r * r * Cn) / J, r * Kn / J, r * Cn / J],
            [0.0, 0.0, 0.0, 1.0],
            [r * Kn / M, r * Cn / M, -Kn / M, -Cn / M],
        ]
    )
    B = np.array([0.0, 1.0 / J, 0.0, 0.0])
    return A, B


def current_to_position_model(p: StageParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Friction-free linear model from current [A] to table position [m]: (A, B, C)."""
    A, B = linear_matrices(p)
    return A, (B * p.km_nm_per_a).reshape(4, 1), np.array([[0.0, 0.0, 1.0, 0.0]])


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation over h via one augmented matrix exponential."""
    n = A.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = A
    aug[:n, n] = B
    e = expm(aug * h)
    return np.ascontiguousarray(e[:n, :n]), np.ascontiguousarray(e[:n, n])


def friction_vector(p: StageParams) -> np.ndarray:
    """LuGre parameters packed for the kernel: [Tc, Ts, ws, sigma0, sigma1]."""
    f = p.friction
    return np.array(
        [
            f.coulomb_nm,
            f.coulomb_nm * f.static_ratio,
            f.stribeck_rad_s,
            f.sigma0_nm_per_rad,
            f.sigma1_nms_per_rad,
        ]
    )


@numba.njit(cache=True, inline="always")
def _bristle(z0, w, h, tc, ts, ws, s0, s1):
    """Exact LuGre bristle update over h at frozen speed w.

    Returns (z(h), mean friction torque over h).
    """
    if tc <= 0.0 or s0 <= 0.0:
        return 0.0, 0.0
    g = tc + (ts - tc) * math.exp(-(w / ws) ** 2)
    a = s0 * abs(w) / g
    ah = a * h
    if ah < 1e-6:
        # Series of phi = (1 - e^-ah)/a and psi = (h - phi)/(a h) for small a h.
        phi = h * (1.0 - 0.5 * ah)
        psi = h * (0.5 - ah / 6.0)
    else:
        phi = -math.expm1(-ah) / a
        psi = (h - phi) / ah
    z1 = z0 * (1.0 - a * phi) + w * phi
    z_mean = z0 * phi / h + w * psi
    return z1, s0 * z_mean + s1 * (z1 - z0) / h


@numba.njit(cache=True)
def integrate_sample(s, z, torque_in, ad, bd, ad_half, bd_half, fr, n_sub, h):
    """Advance state s (in place) and bristle z over one sample with constant input torque.

    Returns (z, mean friction torque over the sample [N m]).
    """
    tc, ts, ws, s0, s1 = fr[0], fr[1], fr[2], fr[3], fr[4]
    tmp = np.empty(4)
    tf_sum = 0.0
    for _ in range(n_sub):
        # Predictor: half a sub-step with the friction of the start of the sub-step.
        _, tf0 = _bristle(z, s[1], 0.5 * h, tc, ts, ws, s0, s1)
        u0 = torque_in - tf0
        w_half = bd_half[1] * u0
        for j in range(4):
            w_half += ad_half[1, j] * s[j]
        # Corrector: the full sub-step with friction averaged at the midpoint speed.
        z, tf = _bristle(z, w_half, h, tc, ts, ws, s0, s1)
        u = torque_in - tf
        for i in range(4):
            acc = bd[i] * u
            for j in range(4):
                acc += ad[i, j] * s[j]
            tmp[i] = acc
        for i in range(4):
            s[i] = tmp[i]
        tf_sum += tf
    return z, tf_sum / n_sub


@numba.njit(cache=True)
def drive_sample(s, z, cmd_a, amp, ad, bd, ad_half, bd_half, fr, n_sub, h):
    """One sample of the drive: amplifier limits, then the mechanics (see integrate_sample).

    amp = [Km, current limit, voltage limit, back EMF, winding resistance, Csd, T].
    Returns (z, applied current [A], saturated (at the current limit, or the command cut
    by either limit), mean friction torque [N m], friction energy of the sample [J]).
    """
    km, i_max, v_max, ke, res, csd, t_s = amp[0], amp[1], amp[2], amp[3], amp[4], amp[5], amp[6]
    w0 = s[1]
    emf = ke * w0
    hi = min(i_max, (v_max - emf) / res)
    lo = max(-i_max, (-v_max - emf) / res)
    i = min(max(cmd_a, lo), hi)
    z, tf = integrate_sample(s, z, km * i, ad, bd, ad_half, bd_half, fr, n_sub, h)
    w_mean = 0.5 * (w0 + s[1])
    energy = (abs(tf * w_mean) + csd * w_mean * w_mean) * t_s
    # at a limit: the current at +/-i_max (a command of exactly 6 A is at it too) or cut
    return z, i, i != cmd_a or abs(i) >= i_max, tf, energy
