#!/usr/bin/env python3
"""Controller SIGKILL/restart cycles on the separate-process arrangement: does every
replacement controller hear the stage and drive it, and how soon?

    ./scripts/setup.sh && source scripts/env.sh
    python scripts/restart_cycles.py --cycles 100

The simulator runs in realtime (5 kHz of wall time, samples whether or not anyone
answers) and its controller in a process of its own. Each cycle SIGKILLs the controller
(a crash: no clean-up), waits until the stage reports that no command reaches it, starts
a new controller with the same command line and measures the time from that spawn to the
first stage/timing report in which the stage counts commands again. Commands the stage
received are its samples minus the missing ones plus the late ones (TimingStats), so a
replacement counts only once its commands arrive at the simulator: it has discovered
the stage, heard stage/state and answered. Nothing is renewed or retried.

Last line: `restart_cycles: N cycles, N heard within 3 s, max X.XX s`. Exit status 0 when
every replacement was heard within --within-s.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from nctf_bringup.client import GraphClient
from nctf_bringup.graph import DISCOVERY_MODES, Graph
from nctf_msgs.msg import TimingStats

STATS_EVERY = 100
"""The simulator's stage/timing period here, samples (20 ms): the resolution of the times."""


class StageCommands:
    """The simulator's count of commands received, from stage/timing, on a participant
    of this script's own."""

    def __init__(self, domain: int) -> None:
        self.client = GraphClient(domain, "restart_cycles_observer")
        self.received: int | None = None
        self.heard_wall = 0.0
        self.client.subscribe(TimingStats, "stage/timing", self._on_timing, 10)

    def _on_timing(self, m: TimingStats) -> None:
        self.received = int(m.samples) - int(m.missing_commands) + int(m.late_commands)
        self.heard_wall = time.monotonic()

    def wait(self, cond, timeout_s: float, what: str) -> float:
        """Spin until cond() holds; the wall time it did. TimeoutError naming `what`."""
        self.client.spin_until(cond, timeout_s, what)
        return time.monotonic()

    def settled(self, quiet_reports: int = 3, timeout_s: float = 10.0) -> int:
        """The count once `quiet_reports` reports in a row did not change it (no
        controller answering)."""
        deadline = time.monotonic() + timeout_s
        last, same, seen = self.received, 0, self.heard_wall
        while same < quiet_reports:
            if time.monotonic() > deadline:
                raise TimeoutError(f"the stage still counted commands {timeout_s:g} s after "
                                   "the controller was killed")
            self.client.executor.spin_once(timeout_sec=0.05)
            if self.heard_wall != seen:
                seen = self.heard_wall
                same = same + 1 if self.received == last else 0
                last = self.received
        return last

    def close(self) -> None:
        self.client.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=100)
    ap.add_argument("--within-s", type=float, default=3.0,
                    help="a replacement must drive the stage this soon after its spawn")
    ap.add_argument("--give-up-s", type=float, default=60.0,
                    help="a replacement not heard this long ends the script (failure)")
    ap.add_argument("--drive-s", type=float, default=1.0,
                    help="how long each replacement drives the stage before it is killed")
    ap.add_argument("--domain", type=int, default=224, help="ROS_DOMAIN_ID of the graph")
    ap.add_argument("--discovery", choices=DISCOVERY_MODES, default=None,
                    help="scripts/env.sh's NCTF_DISCOVERY (default: this shell's)")
    ap.add_argument("--run-dir", type=Path, default=None, help="logs (default: a temp dir)")
    args = ap.parse_args(argv)
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix="restart_cycles-"))
    graph = Graph(args.domain, nodes=("sim", "controller"), time_mode="realtime",
                  sim_params={"stats_every": STATS_EVERY}, discovery=args.discovery,
                  run_dir=run_dir, log=lambda line: print(line, flush=True))
    times: list[float] = []
    with graph:
        observer = StageCommands(graph.domain)
        try:
            observer.wait(lambda: observer.received is not None, 30.0, "stage/timing")
            start = observer.received
            observer.wait(lambda: observer.received > start, 30.0,
                          "commands from the first controller")
            for cycle in range(1, args.cycles + 1):
                graph.kill("controller")
                base = observer.settled()
                spawned = time.monotonic()
                graph.restart("controller")
                try:
                    heard = observer.wait(lambda base=base: observer.received > base,
                                          args.give_up_s, f"cycle {cycle}: the replacement")
                except TimeoutError as exc:
                    print(f"{exc}; its log:\n{graph.newest_log('controller')[-1500:]}",
                          file=sys.stderr)
                    times.append(float("inf"))
                    break
                times.append(heard - spawned)
                print(f"cycle {cycle}: driving the stage {times[-1]:.2f} s after its spawn",
                      flush=True)
                until = time.monotonic() + args.drive_s
                observer.wait(lambda until=until: time.monotonic() > until, args.drive_s + 1,
                              "the drive time")
        finally:
            observer.close()
    within = sum(t <= args.within_s for t in times)
    print(f"logs in {run_dir}")
    print(f"restart_cycles: {len(times)} cycles, {within} heard within {args.within_s:g} s, "
          f"max {max(times, default=0.0):.2f} s")
    return 0 if within == len(times) == args.cycles else 1


if __name__ == "__main__":
    sys.exit(main())
