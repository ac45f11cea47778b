#!/usr/bin/env python3
"""The paper's Section 6 studies (Figs. 17-21) as a sweep on dask.distributed: the same
as `sweep section6` (nctf_bringup.sweeps.cli; docs/sweeps.md), from the source tree.

    python scripts/section6_studies.py [--quick] [--workers N | --scheduler tcp://HOST:PORT]
"""

import sys

from nctf_bringup.sweeps.cli import main

if __name__ == "__main__":
    sys.exit(main(["section6", *sys.argv[1:]]))
