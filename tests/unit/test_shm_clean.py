"""nctf_bringup.graph.shm (scripts/shm_clean.py): Fast DDS shared-memory files left by
dead processes are removed, files a live process holds are not (a clean SHM start for
each graph and test run)."""

from __future__ import annotations

import fcntl
import os

from nctf_bringup.graph import shm as shm_clean


def _touch(d, *names: str) -> None:
    for n in names:
        (d / n).write_bytes(b"x")


def test_unlocked_and_orphaned_files_go_and_held_ones_stay(tmp_path):
    _touch(tmp_path, "fastrtps_0123456789abcdef", "fastrtps_0123456789abcdef_el",  # dead
           "fastrtps_port7411", "fastrtps_port7411_el", "sem.fastrtps_port7411_mutex",  # dead
           "fastrtps_port7413", "sem.fastrtps_port7413_mutex",  # no lock file at all
           "fastrtps_port7415", "fastrtps_port7415_el", "sem.fastrtps_port7415_mutex",  # held
           "someone_elses_file")
    fd = os.open(tmp_path / "fastrtps_port7415_el", os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX)  # as a live participant holds its port's lock
    try:
        removed, kept = shm_clean.clean(tmp_path)
    finally:
        os.close(fd)
    assert sorted(os.listdir(tmp_path)) == [
        "fastrtps_port7415", "fastrtps_port7415_el", "sem.fastrtps_port7415_mutex",
        "someone_elses_file"]
    assert (removed, kept) == (7, 1)
