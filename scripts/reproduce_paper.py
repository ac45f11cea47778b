#!/usr/bin/env python3
"""The main job (./scripts/reproduce.sh runs it in the project's environment):
nctf_bringup.reproduction, also `ros2 run nctf_bringup reproduce_paper` and
`reproduce_paper` on the venv's PATH.
"""

import sys

from nctf_bringup.reproduction import main

if __name__ == "__main__":
    sys.exit(main())
