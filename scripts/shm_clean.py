#!/usr/bin/env python3
"""Remove the Fast DDS shared-memory files no live process uses, from the source tree
with any python3: nctf_bringup.graph.shm."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "ros2_ws/src/nctf_bringup"))
from nctf_bringup.graph.shm import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
