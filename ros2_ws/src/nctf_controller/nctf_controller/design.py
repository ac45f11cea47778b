"""NCTF design rules and the sampled-data linear stability analysis.

Maeda & Sato, "Practical control method for ultra-precision positioning using a
ballscrew mechanism", Precision Engineering 32 (2008) 309-318, Sections 3.2 and 4.

SI units throughout: K in m/(A s), KP in A s/m, KI in A/m, alpha and omega_n in 1/s,
T in s. The paper's mm-based units appear only in the converters at the end of this
module, whose names carry the unit (``kp_a_s_per_mm`` and friends).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = [
    "COMPENSATORS_OMEGA_N_T",
    "MARGIN_OF_SAFETY",
    "Compensator",
    "closed_loop_matrix",
    "closed_loop_spectral_radius",
    "design_compensators",
    "jury_stable",
    "k_from_mm_per_a_s",
    "k_from_open_loop",
    "k_mm_per_a_s",
    "ki_a_per_mm",
    "ki_from_a_per_mm",
    "kp_a_s_per_mm",
    "kp_from_a_s_per_mm",
    "linear_kpu",
    "linear_zeta_limit",
    "macro_loop_char_poly",
    "macro_model",
    "pi_gains",
    "zeta_prac",
]

COMPENSATORS_OMEGA_N_T = (0.02, 0.1, 0.3)
"""omega_n T of the paper's compensators A, B, C (Fig. 10, Section 4.2)."""
MARGIN_OF_SAFETY = 0.6
"""The paper's margin of safety: each compensator at zeta = 0.4 zeta_prac (Fig. 10)."""


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return value


def _nonnegative(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value < 0.0:
        raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
    return value


# --------------------------------------------------------------------------- design rules


def k_from_open_loop(xf_m: float, ur_a: float, tr_s: float) -> float:
    """Macro-model gain K from the open-loop run, Eq. (2).

    Parameters
    ----------
    xf_m : float
        Final displacement of the open-loop run (m), signed.
    ur_a : float
        Constant current applied during the run (A), signed, nonzero.
    tr_s : float
        Duration of the constant current (s), > 0.

    Returns
    -------
    float
        ``K = xf / (ur * tr)`` in m/(A s). The paper's stage gave 32.3 mm/(A s).
    """
    xf_m = float(xf_m)
    ur_a = float(ur_a)
    if not math.isfinite(xf_m):
        raise ValueError(f"xf_m must be finite, got {xf_m!r}")
    if not math.isfinite(ur_a) or ur_a == 0.0:
        raise ValueError(f"ur_a must be finite and nonzero, got {ur_a!r}")
    tr_s = _positive("tr_s", tr_s)
    return xf_m / (ur_a * tr_s)


def pi_gains(zeta: float, omega_n: float, alpha: float, K: float) -> tuple[float, float]:
    """PI compensator gains from damping ratio and natural frequency, Eq. (3a), (3b).

    Parameters
    ----------
    zeta : float
        Damping ratio (-), >= 0.
    omega_n : float
        Natural frequency (rad/s), > 0.
    alpha : float
        NCT inclination near the origin (1/s), > 0.
    K : float
        Macro-model gain (m/(A s)), > 0, Eq. (2).

    Returns
    -------
    kp, ki : tuple of float
        ``KP = 2 zeta omega_n / (alpha K)`` in A s/m (Eq. 3a) and
        ``KI = omega_n**2 / (alpha K)`` in A/m (Eq. 3b).
    """
    zeta = _nonnegative("zeta", zeta)
    omega_n = _positive("omega_n", omega_n)
    alpha_k = _positive("alpha", alpha) * _positive("K", K)
    return 2.0 * zeta * omega_n / alpha_k, omega_n * omega_n / alpha_k


def zeta_prac(omega_n: float, kpu: float, alpha: float, K: float) -> float:
    """Practical stability limit of the damping ratio, Eq. (4) (Eq. (5) for the paper's stage).

    ``zeta_prac = KPu alpha K / (2 omega_n)``: Eq. (3a) solved for zeta with KP = KPu,
    the ultimate gain of the P-only NCTF test. The paper: KPu = 2.4 A s/mm,
    alpha = 505 1/s, K = 32.3 mm/(A s), so ``zeta_prac = 19573.8 / omega_n``.

    Parameters
    ----------
    omega_n : float
        Natural frequency (rad/s), > 0.
    kpu : float
        Ultimate proportional gain (A s/m), > 0.
    alpha : float
        NCT inclination (1/s), > 0.
    K : float
        Macro-model gain (m/(A s)), > 0.

    Returns
    -------
    float
        zeta_prac (-), dimensionless, so the same in SI and in the paper's mm units.
    """
    omega_n = _positive("omega_n", omega_n)
    return _positive("kpu", kpu) * _positive("alpha", alpha) * _positive("K", K) / (2.0 * omega_n)


@dataclass(frozen=True)
class Compensator:
    """One PI compensator of the Fig. 10 family.

    Attributes
    ----------
    name : str
        Label ("A", "B", "C" in the paper).
    omega_n : float
        Natural frequency (rad/s).
    zeta : float
        Damping ratio (-).
    kp : float
        Proportional gain (A s/m), Eq. (3a).
    ki : float
        Integral gain (A/m), Eq. (3b).
    omega_n_T : float
        omega_n times the sampling period (rad).
    """

    name: str
    omega_n: float
    zeta: float
    kp: float
    ki: float
    omega_n_T: float  # noqa: N815 (the paper's omega_n T)


def design_compensators(
    kpu: float,
    alpha: float,
    K: float,
    T: float,
    omega_n_T_values: Sequence[float],
    margin: float = MARGIN_OF_SAFETY,
    names: Sequence[str] = ("A", "B", "C"),
) -> list[Compensator]:
    """Compensators at a margin of safety below zeta_prac, Section 4.2 (Fig. 10).

    Each compensator uses ``zeta = (1 - margin) * zeta_prac(omega_n)`` (Eq. 4) and the
    gains of Eq. (3). Along zeta_prac, KP stays at ``(1 - margin) * KPu`` while KI grows
    as omega_n**2: the paper's A, B, C use margin 0.6 (40 % of zeta_prac).

    Parameters
    ----------
    kpu : float
        Ultimate proportional gain (A s/m).
    alpha : float
        NCT inclination (1/s).
    K : float
        Macro-model gain (m/(A s)).
    T : float
        Sampling period (s).
    omega_n_T_values : sequence of float
        omega_n * T for each compensator (rad), > 0.
    margin : float
        Margin of safety in [0, 1).
    names : sequence of str
        One name per value of ``omega_n_T_values``.

    Returns
    -------
    list of Compensator
    """
    T = _positive("T", T)
    margin = float(margin)
    if not (0.0 <= margin < 1.0):
        raise ValueError(f"margin must be in [0, 1), got {margin!r}")
    if len(names) != len(omega_n_T_values):
        raise ValueError(
            f"need one name per omega_n_T value: {len(names)} names, {len(omega_n_T_values)} values"
        )
    out = []
    for name, wt in zip(names, omega_n_T_values, strict=True):
        omega_n = _positive("omega_n_T", wt) / T
        zeta = (1.0 - margin) * zeta_prac(omega_n, kpu, alpha, K)
        kp, ki = pi_gains(zeta, omega_n, alpha, K)
        out.append(Compensator(str(name), omega_n, zeta, kp, ki, float(wt)))
    return out


# ------------------------------------------------------------ sampled-data linear analysis


def macro_model(alpha: float, K: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """State space of the linear macro model X/U = K alpha / (s (s + alpha)), Eq. (1).

    States ``[x (m), v (m/s)]``, input current (A), output table position (m).

    Returns
    -------
    A, B, C : ndarray
        Shapes (2, 2), (2, 1), (1, 2).
    """
    alpha = _positive("alpha", alpha)
    K = _positive("K", K)
    A = np.array([[0.0, 1.0], [0.0, -alpha]])
    B = np.array([[0.0], [K * alpha]])
    C = np.array([[1.0, 0.0]])
    return A, B, C


def _zoh(A: np.ndarray, B: np.ndarray, T: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation via the augmented matrix exponential. (scipy is
    imported here: the controller node imports this module for k_from_open_loop only,
    and scipy.linalg would add 0.3 s to its start-up, a restarted controller's downtime.)"""
    from scipy.linalg import expm

    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * T)
    return E[:n, :n], E[:n, n:]


def _check_plant(A, B, C) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float).reshape(A.shape[0], 1)
    C = np.asarray(C, dtype=float).reshape(1, A.shape[0])
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be square, got shape {A.shape}")
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(B)) and np.all(np.isfinite(C))):
        raise ValueError("plant matrices must be finite")
    return A, B, C


def _check_delay(delay_samples: int) -> int:
    if delay_samples not in (0, 1):
        raise ValueError(f"delay_samples must be 0 or 1, got {delay_samples!r}")
    return int(delay_samples)


def _sampled_plant(A, B, C, T: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(Ad, Bd, C, T) of the checked plant, ZOH-discretised at the checked period T."""
    A, B, C = _check_plant(A, B, C)
    T = _positive("T", T)
    return (*_zoh(A, B, T), C, T)


def closed_loop_matrix(
    A, B, C, T: float, kp: float, ki: float, alpha: float, delay_samples: int = 1
) -> np.ndarray:
    """Closed-loop state matrix of the Fig. 7 sampled-data loop near the NCT origin.

    The loop, per sample k, with a constant reference (taken as 0: stability does not
    depend on it):

    - plant: ZOH at T of ``dx/dt = A x + B u_applied``, measurement ``y_k = C x_k``;
    - velocity by backward difference ``v_k = (y_k - y_{k-1}) / T``;
    - NCT linear part ``up_k = alpha e_k - v_k`` with ``e_k = -y_k``;
    - PI: ``u_k = kp up_k + ui_k``, ``ui_{k+1} = ui_k + ki T up_k`` (the same forward-Euler
      integrator, output using ui before its update, as ``NctfCompensator``);
    - ``u_applied_k = u_{k - delay_samples}``.

    State: ``[plant x (n), y_{k-1}, ui (only if ki != 0), u_{k-1} (only if delay 1)]``. With
    ``ki == 0`` the integrator state is left out: it would be a decoupled eigenvalue at
    exactly 1 and hide the answer.

    Returns
    -------
    ndarray
        The square closed-loop matrix.
    """
    Ad, Bd, C, T = _sampled_plant(A, B, C, T)
    return _closed_loop(Ad, Bd, C, T, kp, ki, alpha, _check_delay(delay_samples))


def _closed_loop(Ad, Bd, C, T, kp, ki, alpha, d) -> np.ndarray:
    """``closed_loop_matrix`` from the already discretised plant (Ad, Bd)."""
    kp = _nonnegative("kp", kp)
    ki = _nonnegative("ki", ki)
    alpha = _nonnegative("alpha", alpha)
    n = Ad.shape[0]
    has_i = ki != 0.0
    iy = n
    ii = n + 1
    iu = n + 1 + int(has_i)
    size = n + 1 + int(has_i) + d
    # up_k = g_x @ x + g_y * y_{k-1}
    g_x = -(alpha + 1.0 / T) * C[0]
    g_y = 1.0 / T
    # u_k = kp up_k + ui_k as a row over the state
    u_row = np.zeros(size)
    u_row[:n] = kp * g_x
    u_row[iy] = kp * g_y
    if has_i:
        u_row[ii] = 1.0
    Acl = np.zeros((size, size))
    Acl[:n, :n] = Ad
    if d == 0:
        Acl[:n, :] += np.outer(Bd[:, 0], u_row)
    else:
        Acl[:n, iu] = Bd[:, 0]
        Acl[iu, :] = u_row
    Acl[iy, :n] = C[0]
    if has_i:
        Acl[ii, ii] = 1.0
        Acl[ii, :n] += ki * T * g_x
        Acl[ii, iy] += ki * T * g_y
    return Acl


def closed_loop_spectral_radius(
    A, B, C, T: float, kp: float, ki: float, alpha: float, delay_samples: int = 1
) -> float:
    """Spectral radius of the Fig. 7 closed loop (see ``closed_loop_matrix``).

    The loop is asymptotically stable iff the returned value is < 1.
    """
    Acl = closed_loop_matrix(A, B, C, T, kp, ki, alpha, delay_samples)
    return float(np.max(np.abs(np.linalg.eigvals(Acl))))


def _stable(Ad, Bd, C, T, kp, ki, alpha, d) -> bool:
    rho = np.max(np.abs(np.linalg.eigvals(_closed_loop(Ad, Bd, C, T, kp, ki, alpha, d))))
    return bool(rho < 1.0)


def _scan_grid(name: str, bounds: tuple[float, float]) -> np.ndarray:
    """The geometric scan of a stability search: 40 points per decade over `bounds`."""
    lo, hi = (_positive(name, b) for b in bounds)
    return np.geomspace(lo, hi, int(40 * math.log10(hi / lo)) + 2)


def _first_boundary(stable_at, grid: np.ndarray, rtol: float) -> float:
    """Upper edge of the first stable interval on ``grid``, refined by bisection.

    Returns nan if no grid point is stable (an answer: no stable value in the range);
    raises ValueError if the top of the grid is still stable (the range is too small).
    """
    flags = [stable_at(g) for g in grid]
    for i in range(len(grid) - 1):
        if flags[i] and not flags[i + 1]:
            lo, hi = float(grid[i]), float(grid[i + 1])
            while hi - lo > rtol * hi:
                mid = 0.5 * (lo + hi)
                if stable_at(mid):
                    lo = mid
                else:
                    hi = mid
            return 0.5 * (lo + hi)
    if not any(flags):
        return math.nan
    raise ValueError("the loop is still stable at the top of the search range")


def linear_kpu(
    A,
    B,
    C,
    T: float,
    alpha: float,
    delay_samples: int = 1,
    *,
    kp_range: tuple[float, float] = (1e-3, 1e8),
    rtol: float = 1e-9,
) -> float:
    """Linear ultimate gain of P-only NCTF (ki = 0) on the Fig. 7 loop.

    A geometric scan of KP over ``kp_range`` (A s/m, 40 points per decade) finds the first
    stable grid point followed by an unstable one, and bisection refines that crossing
    of spectral radius 1 to a relative width ``rtol``. For the Fig. 2b model built from
    Table 1 (laser feedback, alpha = 505 1/s, T = 0.2 ms) this gives about 0.57 A s/mm
    with one sample of delay and 0.65 with none, against the paper's measured
    KPu = 2.4 A s/mm: friction, absent here, stabilises the real loop.

    Returns
    -------
    float
        The smallest KP (A s/m) at which the loop loses stability; nan if no KP in
        ``kp_range`` is stable.

    Raises
    ------
    ValueError
        If the loop is still stable at the top of ``kp_range``.
    """
    d = _check_delay(delay_samples)
    Ad, Bd, C, T = _sampled_plant(A, B, C, T)
    return _first_boundary(lambda kp: _stable(Ad, Bd, C, T, kp, 0.0, alpha, d),
                           _scan_grid("kp_range", kp_range), rtol)


def linear_zeta_limit(
    A,
    B,
    C,
    T: float,
    alpha: float,
    K: float,
    omega_n_T: float,
    delay_samples: int = 1,
    *,
    zeta_range: tuple[float, float] = (1e-3, 1e4),
    rtol: float = 1e-9,
) -> float:
    """Largest stable zeta for a fixed omega_n T with the Eq. (3) gains (Fig. 8).

    For each zeta the gains are ``pi_gains(zeta, omega_n_T / T, alpha, K)`` and the loop
    is that of ``closed_loop_matrix``. Very small zeta is usually unstable too (almost a
    pure integral controller), so the scan (geometric, 40 points per decade over
    ``zeta_range``) returns the upper edge of the first stable interval.

    Returns
    -------
    float
        The linear stability limit of zeta (-); nan if no zeta in ``zeta_range`` is
        stable (e.g. omega_n T = 0.4 with one sample of delay and the macro model).

    Raises
    ------
    ValueError
        If the loop is still stable at the top of ``zeta_range``.
    """
    d = _check_delay(delay_samples)
    Ad, Bd, C, T = _sampled_plant(A, B, C, T)
    omega_n = _positive("omega_n_T", omega_n_T) / T

    def stable_at(zeta: float) -> bool:
        kp, ki = pi_gains(zeta, omega_n, alpha, K)
        return _stable(Ad, Bd, C, T, kp, ki, alpha, d)

    return _first_boundary(stable_at, _scan_grid("zeta_range", zeta_range), rtol)


def macro_loop_char_poly(
    alpha: float, K: float, T: float, kp: float, ki: float, delay_samples: int = 1
) -> np.ndarray:
    """Characteristic polynomial of the Fig. 7 loop with the macro model, by z-transforms.

    Built from pulse transfer functions, independently of ``closed_loop_matrix``:
    ZOH plant ``G(z) = (K/alpha) (b1 z + b0) / ((z - 1)(z - p))`` with ``p = exp(-alpha T)``,
    ``b1 = alpha T - 1 + p``, ``b0 = 1 - p - alpha T p``; velocity and NCT line
    ``up = -((alpha + 1/T) z - 1/T) / z * y``; PI ``u = (kp (z - 1) + ki T) / (z - 1) * up``
    (the factor ``z - 1`` is left out when ``ki == 0``); delay ``z**-delay_samples``.

    Returns
    -------
    ndarray
        Coefficients in descending powers of z (numpy convention), for ``jury_stable``.
    """
    alpha = _positive("alpha", alpha)
    K = _positive("K", K)
    T = _positive("T", T)
    kp = _nonnegative("kp", kp)
    ki = _nonnegative("ki", ki)
    d = _check_delay(delay_samples)
    p = math.exp(-alpha * T)
    num_g = (K / alpha) * np.array([alpha * T - 1.0 + p, 1.0 - p - alpha * T * p])
    den_g = np.polymul([1.0, -1.0], [1.0, -p])
    num_v = np.array([alpha + 1.0 / T, -1.0 / T])
    if ki != 0.0:
        num_c = np.polymul(num_v, [kp, ki * T - kp])
        den_c = np.polymul([1.0, 0.0], [1.0, -1.0])
    else:
        num_c = kp * num_v
        den_c = np.array([1.0, 0.0])
    den_c = np.polymul(den_c, [1.0] + [0.0] * d)
    return np.polyadd(np.polymul(den_g, den_c), np.polymul(num_g, num_c))


def jury_stable(char_poly_coeffs: Sequence[float]) -> bool:
    """Jury's stability test: are all zeros strictly inside the unit circle?

    Jury's table in the form of Astrom & Wittenmark, *Computer-Controlled Systems*,
    Sec. 3.3: for ``P(z) = a0 z^n + ... + an`` (made ``a0 > 0``), each row is reduced by
    ``a_k <- a_k - (an/a0) a_{n-k}``, which drops the degree by one; all zeros are inside
    the unit circle iff the leading coefficient of every row stays positive. No
    polynomial roots are computed.

    Parameters
    ----------
    char_poly_coeffs : sequence of float
        Coefficients in descending powers of z; the leading one must be nonzero.

    Returns
    -------
    bool
        True if stable. A zero on the unit circle gives False (up to rounding).
    """
    a = [float(c) for c in char_poly_coeffs]
    if not a or a[0] == 0.0 or not all(math.isfinite(c) for c in a):
        raise ValueError("need finite coefficients with a nonzero leading coefficient")
    if a[0] < 0.0:
        a = [-c for c in a]
    while len(a) > 1:
        ratio = a[-1] / a[0]
        a = [a[k] - ratio * a[-1 - k] for k in range(len(a) - 1)]
        if not a[0] > 0.0:
            return False
    return True


# ------------------------------------------------------------------- unit converters (mm)


def kp_a_s_per_mm(kp: float) -> float:
    """KP from A s/m (SI) to the paper's A s/mm."""
    return float(kp) * 1e-3


def kp_from_a_s_per_mm(kp_a_s_per_mm_value: float) -> float:
    """KP from the paper's A s/mm to A s/m (SI)."""
    return float(kp_a_s_per_mm_value) * 1e3


def ki_a_per_mm(ki: float) -> float:
    """KI from A/m (SI) to A/mm."""
    return float(ki) * 1e-3


def ki_from_a_per_mm(ki_a_per_mm_value: float) -> float:
    """KI from A/mm to A/m (SI)."""
    return float(ki_a_per_mm_value) * 1e3


def k_mm_per_a_s(K: float) -> float:
    """K from m/(A s) (SI) to the paper's mm/(A s)."""
    return float(K) * 1e3


def k_from_mm_per_a_s(k_mm_per_a_s_value: float) -> float:
    """K from the paper's mm/(A s) to m/(A s) (SI)."""
    return float(k_mm_per_a_s_value) * 1e-3
