#!/usr/bin/env python3
"""Per-sample cost of the NCTF control core (pure Python, no ROS).

Prints microseconds per call of Nct.rate and of ControllerCore.step in each mode, for
comparison with the 200 us sample period at 5 kHz. Figures only; nothing is asserted.

    python scripts/bench_controller.py [n_samples]
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np
from nctf_controller.control_law import ControllerCore
from nctf_controller.nct import Nct

T = 2e-4


def coulomb_nct(n_knots: int = 64) -> Nct:
    """65-knot NCT like build_nct's: straight to 0.7 um, then sqrt(2 a e), a = 0.081."""
    e_join = 0.7e-6
    e = np.geomspace(e_join, 20e-3, n_knots)
    r = np.sqrt(2 * 0.081 * e)
    return Nct(np.r_[0.0, e], np.r_[0.0, r], r[0] / e_join)


def per_call_us(fn, args, repeat: int = 3) -> float:
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for a in args:
            fn(*a)
        best = min(best, time.perf_counter() - t0)
    return best / len(args) * 1e6


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 100_000
    rng = np.random.default_rng(0)
    errors = rng.uniform(-5e-3, 5e-3, n).tolist()
    xs = (1e-2 + np.cumsum(rng.normal(0, 2e-9, n))).tolist()
    ref = 1e-2 + 1e-6

    print(f"{n} calls each, best of 3, Python {sys.version.split()[0]}")
    for name, nct in (
        ("linear (2 knots)", Nct.linear(505.0)),
        ("coulomb (65 knots)", coulomb_nct()),
    ):
        print(f"  Nct.rate, {name:20s}: {per_call_us(nct.rate, [(e,) for e in errors]):6.3f} us")
    loop_us = per_call_us(lambda e: None, [(e,) for e in errors])
    print(f"  (empty Python call for comparison)    : {loop_us:6.3f} us")

    nct = coulomb_nct()
    setups = {
        "idle": {},
        "open_loop": {"current_a": 1.0, "duration_s": 1.0},
        "p_nctf": {"nct": nct, "kp": 2400.0},
        "nctf": {"nct": nct, "kp": 960.0, "ki": 3.1e5, "antiwindup": True},
        "pid": {
            "pid_params": {
                "p": 2e5,
                "i": 1e7,
                "d": 500.0,
                "antiwindup_strategy": "conditional_integration",
            }
        },
    }
    args = [(x, ref) for x in xs]
    for mode, opts in setups.items():
        core = ControllerCore(T)
        core.configure(mode, **opts)
        core.reset(xs[0])
        us = per_call_us(core.step, args)
        print(
            f"  ControllerCore.step, {mode:10s}        : {us:6.3f} us "
            f"({us / (T * 1e6) * 100:4.1f} % of the 200 us period)"
        )
        core.reset(xs[0])
        us_state = per_call_us(lambda x, r, c=core: (c.step(x, r), c.state()), args)
        print(f"    with state() each sample            : {us_state:6.3f} us")


if __name__ == "__main__":
    main()
