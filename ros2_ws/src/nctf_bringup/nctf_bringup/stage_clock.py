"""Following the stage's time from outside the graph: /clock and stage/timing, with a
deadline on silence (scripts/soak.py runs its steps by it)."""

from __future__ import annotations

import time

from nctf_msgs.msg import TimingStats
from rosgraph_msgs.msg import Clock

from .client import GraphClient


class StageClock:
    """The stage's /clock and stage/timing, on a participant of its own; TimeoutError
    when /clock is silent for `silence_s` of wall time (the stage has stopped), so that
    whoever follows stage time never waits without end."""

    def __init__(self, domain: int, silence_s: float = 30.0,
                 node_name: str = "stage_clock") -> None:
        self.silence_s = silence_s
        self.t: float | None = None  # newest stage time heard [s]
        self.heard_wall = time.monotonic()
        self.timing: list = []
        self.client = GraphClient(domain, node_name)
        self.client.subscribe(Clock, "/clock", self._on_clock, 10)
        self.client.subscribe(TimingStats, "stage/timing", self.timing.append, 100)

    def _on_clock(self, m) -> None:
        self.t = m.clock.sec + m.clock.nanosec * 1e-9
        self.heard_wall = time.monotonic()

    def poll(self, timeout_s: float) -> None:
        """Serve this client's callbacks for up to timeout_s."""
        self.client.executor.spin_once(timeout_sec=timeout_s)
        if time.monotonic() - self.heard_wall > self.silence_s:
            heard = f"{self.t:.3f} s" if self.t is not None else "never heard"
            raise TimeoutError(f"no /clock for {self.silence_s:g} s (stage time {heard})")

    def close(self) -> None:
        self.client.close()
