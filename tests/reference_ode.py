"""An independent tight-tolerance reference for the plant integrator: scipy's Radau on
the same Fig. 2b + LuGre equations, written out directly (not through the kernel)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from ballscrew_sim.params import StageParams
from scipy.integrate import solve_ivp


def rhs_factory(p: StageParams, current: Callable[[], float]):
    r, J, M = p.screw_ratio_m_per_rad, p.inertia_kgm2, p.table_mass_kg
    f = p.friction
    tc, ts = f.coulomb_nm, f.coulomb_nm * f.static_ratio

    def rhs(_t: float, y: np.ndarray) -> list[float]:
        th, w, x, v, z = y
        if tc > 0.0:
            g = tc + (ts - tc) * math.exp(-((w / f.stribeck_rad_s) ** 2))
            dz = w - f.sigma0_nm_per_rad * abs(w) * z / g
            tf = f.sigma0_nm_per_rad * z + f.sigma1_nms_per_rad * dz
        else:
            dz, tf = 0.0, 0.0
        fn = p.nut_stiffness_n_per_m * (r * th - x) + p.nut_damping_ns_per_m * (r * w - v)
        dw = (p.km_nm_per_a * current() - p.viscous_nms_per_rad * w - tf - r * fn) / J
        return [w, dw, v, fn / M, dz]

    return rhs


def simulate(
    p: StageParams,
    x0_m: float,
    n_samples: int,
    command: Callable[[int, float], float],
) -> np.ndarray:
    """Table positions at samples 0..n with the command u_k = command(k, x_k), held over
    each sample (zero-order hold, no delay, exact sensor). Integrated sample by sample so
    the hold's discontinuities fall on step boundaries."""
    T = p.sample_period_s
    r = p.screw_ratio_m_per_rad
    y = np.array([x0_m / r, 0.0, x0_m, 0.0, 0.0])
    u = [0.0]
    rhs = rhs_factory(p, lambda: u[0])
    atol = [1e-13, 1e-10, 1e-16, 1e-13, 1e-14]
    xs = [x0_m]
    for k in range(n_samples):
        u[0] = min(max(command(k, y[2]), -p.current_limit_a), p.current_limit_a)
        sol = solve_ivp(rhs, (k * T, (k + 1) * T), y, method="Radau", rtol=1e-11, atol=atol)
        y = sol.y[:, -1]
        xs.append(y[2])
    return np.array(xs)
