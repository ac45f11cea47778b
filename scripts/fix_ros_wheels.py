"""Make the ROS 2 pip wheels usable by colcon/CMake from this interpreter.

The wheels were built in a container whose Python lives in /opt/python/cp311-cp311. Their
CMake export files (share/*/cmake/*Export.cmake) name that Python's include directory and
its numpy include directory, and the ament index's parent_prefix_path markers name that
prefix. This rewrites them to this interpreter's paths. Idempotent: a second run finds
nothing to change.

Usage: python scripts/fix_ros_wheels.py [PREFIX]   (default: sys.prefix, the venv)
"""

from __future__ import annotations

import sys
import sysconfig
from pathlib import Path

BUILD_PREFIX = "/opt/python/cp311-cp311"


def replacements(prefix: Path) -> list[tuple[str, str]]:
    """Old -> new path pairs, most specific first."""
    import numpy

    py_include = sysconfig.get_paths()["include"]
    return [
        (f"{BUILD_PREFIX}/lib/python3.11/site-packages/numpy/_core/include", numpy.get_include()),
        (f"{BUILD_PREFIX}/include/python3.11", py_include),
        (BUILD_PREFIX, str(prefix)),
    ]


def candidate_files(prefix: Path):
    share = prefix / "share"
    yield from share.glob("*/cmake/*.cmake")
    yield from (share / "ament_index" / "resource_index" / "parent_prefix_path").glob("*")


def fix(prefix: Path) -> int:
    pairs = replacements(prefix)
    changed = 0
    for path in candidate_files(prefix):
        if not path.is_file():
            continue
        text = path.read_text(encoding="utf-8", errors="surrogateescape")
        if BUILD_PREFIX not in text:
            continue
        for old, new in pairs:
            text = text.replace(old, new)
        path.write_text(text, encoding="utf-8", errors="surrogateescape")
        changed += 1
    return changed


def main(argv: list[str]) -> int:
    prefix = Path(argv[1]) if len(argv) > 1 else Path(sys.prefix)
    n = fix(prefix)
    print(f"fix_ros_wheels: rewrote {n} file(s) under {prefix}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
