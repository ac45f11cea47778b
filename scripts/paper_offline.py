#!/usr/bin/env python3
"""The paper's design procedure on the in-process plant core: prints paper vs emulation.

No ROS needed: the plant core and the NCTF core stepped together in this process
(nctf_controller.stage.InProcessStage), the same ControllerCore the controller node runs.
`--quick` runs the same pipeline with a reduced step series and a shorter warm-up.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("ballscrew_sim", "nctf_controller"):
    sys.path.insert(0, str(ROOT / "ros2_ws/src" / pkg))

from ballscrew_sim.plant import BallscrewPlant  # noqa: E402
from nctf_controller.procedure import (  # noqa: E402
    ProcedureConfig,
    format_table,
    paper_table,
    run_procedure,
    summarise,
)
from nctf_controller.stage import InProcessStage  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="reduced step series and warm-up")
    ap.add_argument("--seed", type=int, default=1, help="laser noise seed")
    args = ap.parse_args()
    cfg = ProcedureConfig().quick() if args.quick else ProcedureConfig()
    t0 = time.perf_counter()

    def progress(msg: str, frac: float) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s {frac * 100:3.0f}%] {msg}", flush=True)

    res = run_procedure(InProcessStage(BallscrewPlant(seed=args.seed)), cfg, progress)
    print()
    print("Compensators (60% margin of safety):")
    for c in res.compensators:
        print(f"  {c.name}: omega_n T = {c.omega_n_T}, zeta = {c.zeta:.2f}, "
              f"KP = {c.kp / 1e3:.3f} A s/mm, KI = {c.ki / 1e3:.1f} A/mm")
    print("Fig. 9 (omega_n T: zeta_prac, NCTF limit, linear limit):")
    for p, z, lin in zip(res.fig9, res.fig9_zeta_prac, res.fig9_linear, strict=True):
        print(f"  {p.omega_n_T:5.2f}: {z:8.2f} {p.zeta_limit:8.2f} {lin:8.3f}")
    print()
    rows = paper_table(summarise(res))
    print(format_table(rows))
    print(f"\n{sum(r.meets for r in rows)}/{len(rows)} claims met in "
          f"{time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
