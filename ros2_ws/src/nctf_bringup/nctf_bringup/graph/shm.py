"""Remove Fast DDS shared-memory files that no live process uses (a clean SHM start).

A process that dies without closing its participant (SIGKILL, a crash; the fault tests
kill nodes on purpose) leaves its shared-memory segments and port files in /dev/shm, and
a later participant that takes the same port number can open the stale one
(eProsima/Fast-DDS #5053, #5469). Fast DDS's own `fastdds shm clean` removes segments and
ports whose lock file no live process holds; this does the same, and also removes port
files left with no lock file at all (and their `sem.*_mutex`), which that tool does not
look at, when no running process has them mapped. A file in use is never touched.

    python -m nctf_bringup.graph.shm     # prints what it removed, one line
    python scripts/shm_clean.py          # the same, from the source tree
"""

from __future__ import annotations

import fcntl
import os
import re
import sys
from pathlib import Path

SHM = Path("/dev/shm")
_LOCK = re.compile(r"^fastrtps_(port\d{1,5}|[0-9a-z]{16})_(el|sl)$")
_PORT = re.compile(r"^fastrtps_port\d{1,5}$")


def _locked(path: Path) -> bool:
    """True if a live process holds the lock file (Fast DDS locks it while in use)."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def _mapped() -> set[str]:
    """Names of /dev/shm files some running process has mapped or open."""
    names: set[str] = set()
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            text = Path(f"/proc/{pid}/maps").read_text()
        except OSError:
            continue
        names.update(m.group(1) for m in re.finditer(r"/dev/shm/(\S+)", text))
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("/dev/shm/"):
                    names.add(target[len("/dev/shm/"):])
        except OSError:
            continue
    return names


def _remove(path: Path) -> int:
    try:
        path.unlink()
        return 1
    except OSError:
        return 0


def clean(shm: Path = SHM) -> tuple[int, int]:
    """Remove unused Fast DDS files; returns (files removed, files left in use)."""
    if not shm.is_dir():
        return 0, 0
    names = set(os.listdir(shm))
    in_use = _mapped()
    removed = kept = 0
    for name in sorted(names):
        m = _LOCK.match(name)
        if not m:
            continue
        base = f"fastrtps_{m.group(1)}"
        if _locked(shm / name) or base in in_use:
            kept += 1
            continue
        removed += _remove(shm / name) + _remove(shm / base)
        if base.startswith("fastrtps_port"):
            removed += _remove(shm / f"sem.{base}_mutex")
    for name in sorted(set(os.listdir(shm))):
        sem = f"sem.{name}_mutex"
        if _PORT.match(name) and not any(
                (shm / f"{name}_{k}").exists() for k in ("el", "sl")) and not (
                {name, sem} & in_use):
            removed += _remove(shm / name) + _remove(shm / sem)
    return removed, kept


def main() -> int:
    removed, kept = clean()
    print(f"shm_clean: {removed} unused Fast DDS files removed from {SHM}, "
          f"{kept} in use left")
    return 0


if __name__ == "__main__":
    sys.exit(main())
