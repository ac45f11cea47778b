"""ROS_DOMAIN_ID choice: the project's default and a machine-wide lock that keeps
concurrent graphs (test runs, benchmarks) on domains of their own."""

from __future__ import annotations

import contextlib
import fcntl
import os
import random
import tempfile
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

DEFAULT_DOMAIN = 215
"""Domain when neither --domain-id nor ROS_DOMAIN_ID is given. Fast DDS puts domain d on
UDP ports 7400 + 250 d + ...; on Linux the ids that keep clear of the ephemeral port range
(32768-60999) are 0-101 and 215-232. The tests take 1-101 (TEST_DOMAINS), so the
project's default graph never meets a test's."""
TEST_DOMAINS = range(1, 102)
LOCK_DIR = Path(tempfile.gettempdir()) / "nctf-ros-domains"

def default_domain() -> int:
    value = os.environ.get("ROS_DOMAIN_ID", "").strip()
    return int(value) if value else DEFAULT_DOMAIN


@contextlib.contextmanager
def hold_domain(ids: Iterable[int] = TEST_DOMAINS) -> Iterator[int]:
    """Hold a ROS_DOMAIN_ID that no other holder on this machine has (file lock) for as
    long as the context is open, so concurrent test runs never share a graph."""
    LOCK_DIR.mkdir(exist_ok=True)
    ids = list(ids)
    random.Random(os.getpid() ^ time.monotonic_ns()).shuffle(ids)
    for d in ids:
        fh = open(LOCK_DIR / f"{d}.lock", "w")  # noqa: SIM115 - held until released
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            continue
        try:
            yield d
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
            fh.close()
        return
    raise RuntimeError("no free ROS_DOMAIN_ID")
