#!/usr/bin/env python3
"""`nctf` from the source tree, with any python3 (it re-executes itself in the project's
ROS 2 environment): nctf_bringup.cli, also `ros2 run nctf_bringup nctf` and `nctf` on the
venv's PATH."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_ws/src/nctf_bringup"))
from nctf_bringup.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
