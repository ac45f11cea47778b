#!/usr/bin/env python3
"""Design-space sweeps on dask.distributed: the Section 6 studies, the Fig. 9 stability
limits, the Fig. 13 antiwindup cases and grid, and user grids from a YAML file.

    python scripts/sweep.py section6 [--quick]
    python scripts/sweep.py fig9
    python scripts/sweep.py fig13 [--grid]
    python scripts/sweep.py grid my_grid.yaml
    python scripts/sweep.py section6 --scheduler tcp://10.0.0.5:8786

The logic is nctf_bringup.sweeps (docs/sweeps.md): one results file per sweep
(`--out`/<sweep>.sweep.yaml, resumable), the maps as PNGs, the summary on stdout.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("ballscrew_sim", "nctf_controller", "nctf_bringup"):
    sys.path.insert(0, str(ROOT / "ros2_ws/src" / pkg))

from nctf_bringup.sweeps.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
