#!/usr/bin/env python3
"""Figures of the experiments in a bag, as PNG files, from the bag alone, from the source
tree: nctf_bringup.bag_figures.

    python scripts/bag_figures.py BAG [--out DIR]
"""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("nctf_bringup", "nctf_controller"):
    sys.path.insert(0, str(ROOT / "ros2_ws/src" / pkg))

from nctf_bringup.bag_figures import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
