"""Processes by PID: alive or not (the start time guards against a reused PID), stopped
group by group with escalating signals, and strays of this workspace on a domain."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
import subprocess
import time
from collections.abc import Iterable, Sequence
from pathlib import Path

from .nodes import NODES


def _stat(pid: int) -> tuple[str, int, int] | None:
    """(state, process group, start time in clock ticks) of pid, None if it is gone."""
    try:
        raw = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError, PermissionError):
        return None
    fields = raw[raw.rindex(")") + 2:].split()  # after "pid (comm) "
    return fields[0], int(fields[2]), int(fields[19])


def start_ticks(pid: int) -> int | None:
    s = _stat(pid)
    return s[2] if s else None


def is_running(pid: int, ticks: int | None = None) -> bool:
    """pid exists, is not a zombie and (if ticks given) is the same process as then."""
    s = _stat(pid)
    return s is not None and s[0] not in ("Z", "X") and (ticks is None or s[2] == ticks)


def group_members(pgid: int) -> list[int]:
    """Live (non-zombie) processes whose process group is pgid."""
    out = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            s = _stat(int(entry.name))
            if s is not None and s[1] == pgid and s[0] not in ("Z", "X"):
                out.append(int(entry.name))
    return sorted(out)


@dataclasses.dataclass
class StopResult:
    pid: int
    how: str                      # "sigint", "sigterm", "sigkill", "not running"
    returncode: int | None
    survivors: list[int]          # group members still alive at the end (strays)


def _gone(pid: int, ticks: int | None, popen: subprocess.Popen | None) -> bool:
    if popen is not None:
        return popen.poll() is not None
    return not is_running(pid, ticks)


def stop_all(targets: Sequence[tuple[int, int | None, subprocess.Popen | None]],
             grace_s: float = 10.0, term_s: float = 5.0) -> list[StopResult]:
    """Stop processes that each lead their own process group, all at once: SIGINT and
    up to grace_s, then SIGTERM to those left and up to term_s, then SIGKILL to their
    groups. Whatever is left of each group afterwards (children a node started) is
    killed too and reported if it survives. A target is (pid, start ticks or None,
    Popen or None); the ticks guard against a reused PID."""
    how = {pid: ("not running" if _gone(pid, t, p) else "") for pid, t, p in targets}
    for sig, wait_s, name in ((signal.SIGINT, grace_s, "sigint"),
                              (signal.SIGTERM, term_s, "sigterm")):
        left = [(pid, t, p) for pid, t, p in targets if not how[pid]]
        if not left:
            break
        for pid, _, _ in left:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + wait_s
        while left and time.monotonic() < deadline:
            time.sleep(0.05)
            for pid, t, p in list(left):
                if _gone(pid, t, p):
                    how[pid] = name
                    left.remove((pid, t, p))
    for pid, _, _ in targets:
        if not how[pid]:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pid, signal.SIGKILL)
            how[pid] = "sigkill"
    results = []
    for pid, _, p in targets:
        if p is not None:
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=5.0)
        if group_members(pid):
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pid, signal.SIGKILL)
            deadline = time.monotonic() + 5.0
            while group_members(pid) and time.monotonic() < deadline:
                time.sleep(0.05)
        rc = p.returncode if p is not None else None
        results.append(StopResult(pid, how[pid], rc, group_members(pid)))
    return results


def stop_pid(pid: int, *, ticks: int | None = None, popen: subprocess.Popen | None = None,
             grace_s: float = 10.0, term_s: float = 5.0) -> StopResult:
    """stop_all for one process."""
    return stop_all([(pid, ticks, popen)], grace_s, term_s)[0]


def find_strays(domain: int, install: Path, known: Iterable[int] = ()) -> list[tuple[int, str]]:
    """Processes running one of our node executables from `install` with this
    ROS_DOMAIN_ID that are not in `known`: (pid, command line)."""
    exes = {str(install / n.package / "lib" / n.package / n.executable) for n in NODES}
    known = set(known)
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit() or int(entry.name) in known or int(entry.name) == os.getpid():
            continue
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
            environ = (entry / "environ").read_bytes().split(b"\0")
        except (FileNotFoundError, ProcessLookupError, PermissionError):
            continue
        args = [a.decode(errors="replace") for a in argv if a]
        try:
            cwd = os.readlink(entry / "cwd")
        except OSError:
            cwd = "/"
        if not any(os.path.normpath(os.path.join(cwd, a)) in exes for a in args[:3]):
            continue
        if f"ROS_DOMAIN_ID={domain}".encode() in environ and is_running(int(entry.name)):
            found.append((int(entry.name), " ".join(args)))
    return sorted(found)
