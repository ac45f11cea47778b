#!/usr/bin/env python3
"""Fig. 13 study: how the windup overshoot and the time to reach +/-10 nm depend on what
the paper leaves open (compensator C's omega_n T, the open-loop run behind the NCT, the
winding resistance, the friction).

The paper reports 9.3% overshoot without antiwindup and an unchanged time to reach
+/-10 nm; the emulation does not reproduce the second part (README, issue 4). Each row is
the paper's procedure (open loop -> NCT, KPu search -> compensators at 60% margin ->
the 20 mm step with and without antiwindup) on the in-process plant, through
`nctf_controller.procedure.run_procedure`, with one thing changed.

`--grid` runs instead every pairing of six open-loop runs with six omega_n T of C (36
procedures) and ends with how many cases overshoot 5% or more without antiwindup and
their smallest time ratio: whether any combination of those two unknowns gives the
paper's pair of results. Both are sweeps on dask.distributed (nctf_bringup.sweeps, the
same as `scripts/sweep.py fig13 [--grid]`): a LocalCluster with one worker per core
(`--workers N`) or `--scheduler tcp://HOST:PORT`; results in `--out` (default
sweep_results/) as fig13_cases.sweep.yaml or fig13_grid.sweep.yaml (resumable) and a PNG.

`--trace` prints instead the default case's step without antiwindup every 20 ms, with the
integral of up rebuilt from the record (I = integral of (de/dt - NCT rate), velocity by
backward difference as the controller computes it): why the overshoot is an oscillation.

    python scripts/fig13_study.py [--workers 2] [--grid | --trace]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from ballscrew_sim.params import StageParams
from ballscrew_sim.plant import BallscrewPlant
from nctf_bringup.sweeps import antiwindup_sweep
from nctf_bringup.sweeps.cli import add_run_options, run
from nctf_bringup.sweeps.tasks import FIG13_BASE
from nctf_controller.in_process_stage import InProcessStage
from nctf_controller.procedure import run_procedure


def trace() -> None:
    """The default case's 20 mm step without antiwindup, every 20 ms."""
    res = run_procedure(InProcessStage(BallscrewPlant(params=StageParams(), seed=1)),
                        FIG13_BASE)
    rec, ki = res.fig13["without"].record, res.compensators[-1].ki
    e, T = rec.error_m, float(rec.t_s[1] - rec.t_s[0])
    e_rate = np.diff(e, prepend=e[0]) / T
    nct_rate = res.open_loop.nct.rate_array(e)
    integral = np.cumsum(e_rate - nct_rate) * T
    print(f"{'t [ms]':>6s} {'e [mm]':>8s} {'v [mm/s]':>9s} {'NCT [mm/s]':>10s} "
          f"{'I [mm]':>7s} {'KI*I [A]':>9s} {'u [A]':>6s}")
    for k in range(0, min(e.size, 5000), 100):
        print(f"{rec.t_s[k] * 1e3:6.0f} {e[k] * 1e3:8.3f} {-e_rate[k] * 1e3:9.1f} "
              f"{-nct_rate[k] * 1e3:10.1f} {integral[k] * 1e3:7.3f} "
              f"{ki * integral[k]:9.1f} {rec.command_a[k]:6.2f}")
    print(f"KI = {ki / 1e3:.1f} A/mm, KP/KI = {res.compensators[-1].kp / ki * 1e3:.1f} ms")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", action="store_true",
                    help="run the open-loop run x omega_n T grid instead")
    ap.add_argument("--trace", action="store_true",
                    help="print the default case's step without antiwindup instead")
    add_run_options(ap)
    args = ap.parse_args()
    if args.trace:
        trace()
        return 0
    code, _, _ = run(antiwindup_sweep(grid=args.grid, seed=args.seed), args)
    return code


if __name__ == "__main__":
    sys.exit(main())
