#!/usr/bin/env python3
"""Figures of the experiments in a bag, as PNG files, from the bag alone, from the source
tree: nctf_bringup.bag_figures.

    python scripts/bag_figures.py BAG [--out DIR]
"""

import sys

from nctf_bringup.bag_figures import main

if __name__ == "__main__":
    sys.exit(main())
