#!/usr/bin/env python3
"""`graph up|down|status|env` from the source tree, with any python3 (no sourced shell
needed): nctf_bringup.graph.cli, also `ros2 run nctf_bringup graph` and `graph` on the
venv's PATH."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_ws/src/nctf_bringup"))
from nctf_bringup.graph.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
