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

from nctf_bringup.sweeps.cli import main

if __name__ == "__main__":
    sys.exit(main())
