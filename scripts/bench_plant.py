#!/usr/bin/env python3
"""Benchmark: how many times faster than real time the plant core runs.

One second of stage time is 5000 samples at 5 kHz. Prints samples per wall second and
the ratio to real time for one plant (sample + step per sample, as the simulator node
and the in-process stage drive it) and for the bare compiled kernel, after a warm-up
run that triggers numba's compilation.
"""

from __future__ import annotations

import argparse
import time

from ballscrew_sim.dynamics import drive_sample
from ballscrew_sim.params import StageParams
from ballscrew_sim.plant import BallscrewPlant


def current_profile(k: int) -> float:
    """A move and a stop: 1 A for 0.1 s then 0 A, repeating every 0.5 s."""
    return 1.0 if (k % 2500) < 500 else 0.0


def bench_plant(seconds: float, substeps: int) -> float:
    plant = BallscrewPlant(StageParams(substeps=substeps), x0_m=5e-3)
    n = int(seconds * 5000)
    t0 = time.perf_counter()
    for k in range(n):
        plant.sample()
        plant.step(current_profile(k))
    return n / (time.perf_counter() - t0)


def bench_kernel(seconds: float, substeps: int) -> float:
    plant = BallscrewPlant(StageParams(substeps=substeps), x0_m=5e-3)
    s, z, h = plant.state.copy(), 0.0, plant._h
    n = int(seconds * 5000)
    t0 = time.perf_counter()
    for k in range(n):
        z, *_ = drive_sample(s, z, current_profile(k), plant._amp, plant._ad, plant._bd,
                             plant._ad_half, plant._bd_half, plant._fr, substeps, h)
    return n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=4.0, help="stage time per measurement [s]")
    args = ap.parse_args()
    bench_plant(0.1, 30)  # compile
    print(f"{'what':<34}{'substeps':>9}{'samples/s':>12}{'x real time':>13}")
    for sub in (30, 60):
        for name, fn in (("plant (sample + step)", bench_plant),
                         ("compiled kernel only", bench_kernel)):
            rate = fn(args.seconds, sub)
            print(f"{name:<34}{sub:>9}{rate:>12.0f}{rate / 5000:>13.1f}")


if __name__ == "__main__":
    main()
