#!/usr/bin/env python3
"""The paper's design procedure on the in-process plant core: prints paper vs emulation.

No ROS needed: the plant core and the NCTF core stepped together in this process
(nctf_controller.stage.InProcessStage), the same ControllerCore the controller node runs.
`--quick` runs the same pipeline with a reduced step series and a shorter warm-up.
`--compare-bag BAG` then checks that the bag of a lockstep main job (same seed, same
--quick) holds the same results, every metric equal, not just close: the graph steps the
stage exactly as this process does (docs/design.md). Exit 1 if any differs.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import fields
from pathlib import Path

from ballscrew_sim.plant import BallscrewPlant
from nctf_controller.in_process_stage import InProcessStage
from nctf_controller.paper_table import (
    PaperSummary,
    format_table,
    paper_table,
    summarise,
)
from nctf_controller.procedure import ProcedureConfig, run_procedure


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="reduced step series and warm-up")
    ap.add_argument("--seed", type=int, default=1, help="laser noise seed")
    ap.add_argument("--compare-bag", type=Path, metavar="BAG",
                    help="check a main job's bag against this run (exit 1 on a difference)")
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
    summary = summarise(res)
    rows = paper_table(summary)
    print(format_table(rows))
    print(f"\n{sum(r.meets for r in rows)}/{len(rows)} claims met in "
          f"{time.perf_counter() - t0:.0f} s")
    return compare_bag(args.compare_bag, summary) if args.compare_bag else 0


def compare_bag(bag: Path, here: PaperSummary) -> int:
    """0 if the bag's paper summary equals `here` field by field, else 1 (printed)."""
    from nctf_bringup.paper_report import summary_from_bag

    there, _ = summary_from_bag(bag)
    differ = [f.name for f in fields(PaperSummary)
              if getattr(there, f.name) != getattr(here, f.name)]
    for name in differ:
        print(f"{name} differs:\n  bag:        {getattr(there, name)}\n"
              f"  in-process: {getattr(here, name)}")
    print(f"{bag}: " + (f"{len(differ)} of {len(fields(PaperSummary))} results differ"
                        if differ else "every result equal to this run's"))
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
