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
procedures) and ends with the smallest time ratio among the cases that overshoot 5% or
more without antiwindup: whether any combination of those two unknowns gives the
paper's pair of results.

`--trace` prints instead the default case's step without antiwindup every 20 ms, with the
integral of up rebuilt from the record (I = integral of (de/dt - NCT rate), velocity by
backward difference as the controller computes it): why the overshoot is an oscillation.

    python scripts/fig13_study.py [--jobs 2] [--grid | --trace]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("ballscrew_sim", "nctf_controller"):
    sys.path.insert(0, str(ROOT / "ros2_ws/src" / pkg))

from ballscrew_sim.params import StageParams  # noqa: E402
from ballscrew_sim.plant import BallscrewPlant  # noqa: E402
from nctf_controller.procedure import ProcedureConfig, run_procedure  # noqa: E402
from nctf_controller.stage import InProcessStage  # noqa: E402

BASE = replace(ProcedureConfig(), stability_check=False, resolution=False, step_heights_m=())
"""The procedure up to Fig. 13 (no Fig. 9 check, no Fig. 15 series, no staircases)."""

CASES: list[tuple[str, dict, dict]] = [
    *[(f"C at omega_n T {wt}", {"compensators_omega_n_T": (0.02, 0.1, wt)}, {})
      for wt in (0.1, 0.2, 0.25, 0.27, 0.28, 0.3, 0.33)],
    *[(f"open loop {i:.0f} A for {t * 1e3:.0f} ms",
       {"open_loop_current_a": i, "open_loop_duration_s": t}, {})
      for i, t in ((2.0, 0.12), (4.0, 0.2), (6.0, 0.1))],
    *[(f"winding {r:.0f} ohm", {}, {"winding_resistance_ohm": r}) for r in (1.0, 4.0)],
    *[(f"viscous Csd x{m:g}", {}, {"viscous_nms_per_rad": StageParams().viscous_nms_per_rad * m})
      for m in (2.0, 3.0)],
    *[(f"Coulomb Tc x{m:g}", {}, {"friction": replace(
        StageParams().friction, coulomb_nm=StageParams().friction.coulomb_nm * m)})
      for m in (0.5, 2.0)],
]
"""(label, ProcedureConfig changes, StageParams changes); the defaults are C at 0.3,
6 A for 200 ms, 2 ohm."""

GRID: list[tuple[str, dict, dict]] = [
    (f"{i:.0f} A {t * 1e3:.0f} ms, C at {wt}",
     {"open_loop_current_a": i, "open_loop_duration_s": t,
      "compensators_omega_n_T": (0.02, 0.1, wt)}, {})
    for i, t in ((1.0, 0.38), (2.0, 0.12), (2.0, 0.2), (3.0, 0.2), (4.0, 0.2), (6.0, 0.2))
    for wt in (0.25, 0.27, 0.3, 0.33, 0.36, 0.4)
]
"""The open-loop run behind the NCT against compensator C's omega_n T (1 A for 380 ms and
2 A for 120 ms give the paper's K = 32.3 mm/(A s) in docs/paper-notes.md)."""

GRID_OVERSHOOT = 0.05
"""--grid's summary looks at the cases that overshoot at least this much without antiwindup."""


def run_case(case: tuple[str, dict, dict]) -> tuple[str, float, float | None, float,
                                                     float | None, float]:
    label, cfg_changes, plant_changes = case
    plant = BallscrewPlant(params=replace(StageParams(), **plant_changes), seed=1)
    res = run_procedure(InProcessStage(plant), replace(BASE, **cfg_changes))
    no_aw, aw = res.fig13["without"].metrics, res.fig13["with"].metrics
    return (label, no_aw.overshoot, no_aw.reach_time_s, aw.overshoot, aw.reach_time_s,
            res.open_loop.nct.rate_knots[-1])


def trace() -> None:
    """The default case's 20 mm step without antiwindup, every 20 ms."""
    res = run_procedure(InProcessStage(BallscrewPlant(params=StageParams(), seed=1)), BASE)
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


def _ms(t: float | None) -> str:
    return "never" if t is None else f"{t * 1e3:.0f}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--jobs", type=int, default=2, help="worker processes")
    ap.add_argument("--grid", action="store_true",
                    help="run the open-loop run x omega_n T grid instead")
    ap.add_argument("--trace", action="store_true",
                    help="print the default case's step without antiwindup instead")
    args = ap.parse_args()
    if args.trace:
        trace()
        return 0
    t0 = time.perf_counter()
    print(f"{'case':28s} {'NCT max':>9s} {'overshoot':>10s} {'reach':>7s} "
          f"{'overshoot':>10s} {'reach':>7s} {'reach':>7s}")
    print(f"{'':28s} {'[mm/s]':>9s} {'no AW':>10s} {'[ms]':>7s} {'AW':>10s} {'[ms]':>7s} "
          f"{'ratio':>7s}")
    big: list[float] = []  # time ratios of the cases overshooting GRID_OVERSHOOT (inf: never)
    with ProcessPoolExecutor(args.jobs) as pool:
        for label, os_no, t_no, os_aw, t_aw, vmax in pool.map(run_case,
                                                              GRID if args.grid else CASES):
            ratio = t_no / t_aw if t_no is not None and t_aw else math.inf
            if os_no >= GRID_OVERSHOOT:
                big.append(ratio)
            print(f"{label:28s} {vmax * 1e3:9.1f} {os_no * 100:9.2f}% {_ms(t_no):>7s} "
                  f"{os_aw * 100:9.4f}% {_ms(t_aw):>7s} "
                  f"{'-' if math.isinf(ratio) else f'{ratio:.2f}':>7s}", flush=True)
    if args.grid:
        print(f"\n{len(big)} of {len(GRID)} cases overshoot {GRID_OVERSHOOT:.0%} or more "
              f"without antiwindup; their smallest time ratio: "
              f"{min(big, default=math.nan):.2f}")
    print(f"\nthe paper: 9.3% / under 0.01%, time to reach +/-10 nm unchanged "
          f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
