"""The simulator's realtime mode: 5 kHz ticks of wall time between executor events, in
the executor's own thread (no second Python thread fighting for the GIL)."""

from __future__ import annotations

import threading
import time
from typing import Protocol

import rclpy
from nctf_common import intra_process, realtime


class TickedNode(Protocol):
    lockstep: bool
    sample_period_s: float

    def realtime_tick(self) -> None: ...

    def get_logger(self): ...


def spin_realtime(executor, node: TickedNode, stop: threading.Event) -> None:
    """Realtime: ticks at 5 kHz of wall time between executor events, in one thread.

    Between ticks the executor waits for events (commands, services) until the next
    tick is due; a tick that is due runs first, and then one waiting event is served
    even when the loop is behind: the controller sends one command per tick, so that
    keeps the event queue from growing without bound on a loaded machine (services
    and commands starved for minutes before). Fallen far behind (>50 ms, e.g. the
    machine stalled), the schedule restarts from now rather than racing to catch up."""
    if node.lockstep:
        return  # event-driven: the plain spin serves it
    for line in realtime.tune_loop_thread():
        node.get_logger().info(f"realtime loop: {line}")
    T = node.sample_period_s
    next_t = time.perf_counter() + T
    while rclpy.ok() and not stop.is_set():
        now = time.perf_counter()
        if now >= next_t:
            node.realtime_tick()
            # composed: the controller's answer to this sample is computed now, inside
            # the tick (nothing queued otherwise)
            intra_process.drain()
            next_t += T
            if now - next_t > 0.05:
                next_t = now + T
            executor.spin_once(timeout_sec=0.0)
            continue
        intra_process.spin_once(executor, next_t - now)
