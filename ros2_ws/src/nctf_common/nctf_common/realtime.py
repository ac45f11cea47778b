"""What the simulator's realtime tick loop asks of the OS, as a drive's servo loop would.

- Timer slack 1 ns instead of Linux's default 50 us (prctl PR_SET_TIMERSLACK): with the
  default, a 200 us sleep overshot by about 59 us, a third of the period.
- The loop thread on one core (sched_setaffinity), so the scheduler does not move it.
- SCHED_FIFO on request (NCTF_RT includes fifo) where the process may use it (root, or
  CAP_SYS_NICE / an rtprio limit); a refusal is reported, not hidden. Not by default: on
  two cores a FIFO loop that falls behind runs flat out and starves every other task on
  its core (a test's 5 kHz reader of another process heard nothing for 30 s), and the
  composed loop keeps time without it (docs/design.md).
- The objects made at start-up moved out of the garbage collector's way (gc.freeze), so a
  full collection during a run walks only what the run made.
NCTF_RT chooses them: a comma list of slack, affinity, fifo, gc (default
slack,affinity,gc; "none" for none), to compare them.
"""

from __future__ import annotations

import ctypes
import gc
import os

PR_SET_TIMERSLACK = 29
FIFO_PRIORITY = 10
"""Low among real-time priorities: above every normal task, below the kernel's own
threads (which use 50 and up)."""
SETTINGS = ("slack", "affinity", "fifo", "gc")
DEFAULT_SETTINGS = ("slack", "affinity", "gc")


def _wanted() -> set[str]:
    text = os.environ.get("NCTF_RT", ",".join(DEFAULT_SETTINGS)).strip().lower()
    return set() if text in ("", "none") else {t.strip() for t in text.split(",")}


def set_timer_slack(ns: int = 1) -> str:
    libc = ctypes.CDLL(None, use_errno=True)
    if libc.prctl(PR_SET_TIMERSLACK, ns, 0, 0, 0) != 0:
        return f"timer slack refused: {os.strerror(ctypes.get_errno())}"
    return f"timer slack {ns} ns"


def pin_to_core(index: int = -1) -> str:
    """Pin the calling thread to one of the cores it may use: by default the last (the
    first is where the kernel's interrupt work tends to land)."""
    cores = sorted(os.sched_getaffinity(0))
    if len(cores) < 2:
        return "affinity: one core only, not pinned"
    core = cores[index]
    os.sched_setaffinity(0, {core})
    return f"pinned to core {core} of {len(cores)}"


def use_fifo(priority: int = FIFO_PRIORITY) -> str:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError as exc:
        return f"SCHED_FIFO refused ({exc.strerror}); normal scheduling"
    return f"SCHED_FIFO priority {priority}"


def tune_loop_thread(core: int = -1) -> list[str]:
    """Apply the settings NCTF_RT asks for to the calling thread (pinned to cores[core]);
    what was done, one line each, for the node's log. For realtime only: a lockstep loop
    runs flat out, and under SCHED_FIFO it would starve every other task on its core."""
    wanted = _wanted()
    said = []
    if "slack" in wanted:
        said.append(set_timer_slack())
    if "affinity" in wanted:
        said.append(pin_to_core(core))
    if "fifo" in wanted:
        said.append(use_fifo())
    if "gc" in wanted:
        gc.collect()
        gc.freeze()
        said.append(f"gc: {gc.get_freeze_count()} start-up objects frozen")
    return said or ["no OS settings (NCTF_RT=none)"]
