#!/usr/bin/env python3
"""The paper's Section 6 studies (Figs. 17-21) as a sweep on dask.distributed.

Maeda & Sato, Precision Engineering 32 (2008) 309-318, Section 6: zeta_prac (Eq. 4)
against the NCTF stability limit for a friction-free linear object with four dampings
(Case 1, Fig. 18), the Fig. 2b plant with four Coulomb frictions (Case 2, Fig. 20) and
the calibrated stage with four NCT inclinations (Case 3, Fig. 21); Fig. 19's 1 um steps
at several margins of safety. The same as `scripts/sweep.py section6`: the tasks are
nctf_bringup.studies' functions run by nctf_bringup.sweeps on a LocalCluster (one
worker per core; `--workers N`) or `--scheduler tcp://HOST:PORT`, with a progress bar
on stderr. It prints the summary table and writes to `--out` (default sweep_results/)
section6.sweep.yaml (every task's result, resumable), results.json (the summary) and the
PNG maps. `--quick` runs the same code on fewer objects and points.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("ballscrew_sim", "nctf_controller", "nctf_bringup"):
    sys.path.insert(0, str(ROOT / "ros2_ws/src" / pkg))

from nctf_bringup.studies import StudyConfig  # noqa: E402
from nctf_bringup.sweeps import section6_sweep  # noqa: E402
from nctf_bringup.sweeps.cli import add_run_options, run  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="two objects per case, two omega_n T points (same code path)")
    add_run_options(ap)
    args = ap.parse_args(argv)
    cfg = StudyConfig(seed=args.seed)
    code, _, _ = run(section6_sweep(cfg.quick() if args.quick else cfg), args)
    return code


if __name__ == "__main__":
    sys.exit(main())
