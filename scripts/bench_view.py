#!/usr/bin/env python3
"""Benchmark: the control loop's rate with the Foxglove view and a client subscribed to
different sets of topics, against no subscription and against no view at all.

One graph (the stage, lockstep, NCTF mode holding position, as scripts/bench_graph.py;
the composed stage process by default, --separate for simulator and controller
processes) with foxglove_view, and one WebSocket client
(nctf_bringup.foxglove_client, the `websockets` package, in a thread of this process, as a
browser on the same machine would be). The client cycles through topic sets, one window
of ``--window`` seconds each, ``--cycles`` times, so that load from elsewhere on a
shared machine spreads over every set alike; each window's rate is the simulator's
samples per wall second (stage/timing ``samples`` at the window's ends), the CPU time
the simulator and the controller spent per sample (user + system from /proc: the loop's
own cost, which other load on a shared machine disturbs less than the rate) and the
client's received messages per second. A second graph without the view gives the baseline in
windows of the same length. Printed: median per set and the change against no view.

    source scripts/env.sh
    python scripts/bench_view.py --window 5 --cycles 6 [--max-rate-hz 100]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import threading
import time
from pathlib import Path

import rclpy
from nctf_bringup.foxglove_client import FoxgloveClient, view_key, view_url
from nctf_bringup.graph import Graph
from nctf_msgs.msg import TimingStats
from nctf_msgs.srv import LoadNct, SetControllerMode

SIM = {"stats_every": 50}  # a report every 10 ms of sim time: the rate's resolution
SETS: dict[str, tuple[str, ...]] = {
    "no subscription": (),
    "controller/state (the layout)": ("/controller/state",),
    "controller/state + stage/state": ("/controller/state", "/stage/state"),
    "all four streams": ("/controller/state", "/stage/state", "/stage/truth",
                         "/stage/current_command"),
}


def cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class Probe:
    """The simulator's sample count, from its stage/timing reports."""

    def __init__(self) -> None:
        self.node = rclpy.create_node("bench_view")
        self.samples: int | None = None
        self.node.create_subscription(TimingStats, "stage/timing", self._on, 100)

    def _on(self, m: TimingStats) -> None:
        self.samples = int(m.samples)

    def hold_position(self) -> None:
        for srv, name, req in (
            (LoadNct, "controller/load_nct",
             LoadNct.Request(error_m=[1e-3], error_rate_m_s=[0.505], alpha_per_s=505.0)),
            (SetControllerMode, "controller/set_mode",
             SetControllerMode.Request(mode="nctf", set_gains=True, kp_a_s_per_m=962.0,
                                       ki_a_per_m=1.27e5, antiwindup=True)),
        ):
            cli = self.node.create_client(srv, name)
            if not cli.wait_for_service(timeout_sec=20):
                raise RuntimeError(f"{name} not available")
            fut = cli.call_async(req)
            rclpy.spin_until_future_complete(self.node, fut, timeout_sec=10)
            if not fut.done() or not fut.result().success:
                raise RuntimeError(f"{name} failed")
        self.spin(2.0)

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.02)

    def window(self, seconds: float, loop_pids: list[int]) -> tuple[float, float]:
        """(samples per wall second, loop CPU us per sample) over about `seconds`."""
        self.spin(0.6)  # settle after a change; a fresh report
        s0, t0, c0 = self.samples, time.monotonic(), sum(cpu_s(p) for p in loop_pids)
        self.spin(seconds)
        s1, t1, c1 = self.samples, time.monotonic(), sum(cpu_s(p) for p in loop_pids)
        if s0 is None or s1 is None or s1 <= s0:
            return 0.0, 0.0
        return (s1 - s0) / (t1 - t0), (c1 - c0) / (s1 - s0) * 1e6


def loop_pids(g: Graph) -> list[int]:
    return [p.pid for p in g.procs if p.spec.key in ("stage", "sim", "controller")]


def with_view(args: argparse.Namespace) -> dict[str, list[tuple[float, ...]]]:
    out: dict[str, list[tuple[float, ...]]] = {k: [] for k in SETS}
    with Graph("auto", nodes=args.nodes, time_mode="lockstep", view=True,
               sim_params=SIM,
               view_params={"port": 0, "max_rate_hz": args.max_rate_hz}) as g:
        os.environ["ROS_DOMAIN_ID"] = str(g.domain)
        # composed, the view's CPU is in the stage process's (counted as the loop's)
        view_pid = next(p.pid for p in g.procs if p.spec.key == view_key(g))
        rclpy.init()
        probe = Probe()
        client = FoxgloveClient(view_url(g))
        stop = threading.Event()
        lock = threading.Lock()

        def pump() -> None:
            while not stop.is_set():
                with lock:
                    client.pump(0.05)
                time.sleep(0.001)

        try:
            probe.hold_position()
            client.until(lambda: set(SETS["all four streams"]) <= set(client.got.channels),
                         30, "channels")
            reader = threading.Thread(target=pump, daemon=True)
            reader.start()
            for cycle in range(args.cycles):
                for name, topics in SETS.items():
                    with lock:
                        subs = {client.subscribe(t): t for t in topics}
                    n0 = sum(len(client.got.messages.get(s, [])) for s in subs)
                    c0, t0 = cpu_s(view_pid), time.monotonic()
                    rate, us = probe.window(args.window, loop_pids(g))
                    wall = time.monotonic() - t0
                    n1 = sum(len(client.got.messages.get(s, [])) for s in subs)
                    cpu = (cpu_s(view_pid) - c0) / wall
                    with lock:
                        if subs:
                            client.send_json({"op": "unsubscribe",
                                              "subscriptionIds": list(subs)})
                    out[name].append((rate, (n1 - n0) / wall, cpu, us))
                    print(f"cycle {cycle + 1} {name:<40}: {rate:6.0f} samples/s, loop "
                          f"{us:5.1f} us/sample, "
                          f"{(n1 - n0) / wall:5.0f} msg/s to the client, view CPU "
                          f"{cpu * 100:4.1f}%", flush=True)
        finally:
            stop.set()
            client.close()
            probe.node.destroy_node()
            rclpy.shutdown()
    return out


def without_view(args: argparse.Namespace) -> list[tuple[float, float]]:
    with Graph("auto", nodes=args.nodes, time_mode="lockstep",
               sim_params=SIM) as g:
        os.environ["ROS_DOMAIN_ID"] = str(g.domain)
        rclpy.init()
        probe = Probe()
        try:
            probe.hold_position()
            rates = []
            for cycle in range(args.cycles):
                rates.append(probe.window(args.window, loop_pids(g)))
                print(f"cycle {cycle + 1} {'no view':<40}: {rates[-1][0]:6.0f} samples/s, "
                      f"loop {rates[-1][1]:5.1f} us/sample", flush=True)
            return rates
        finally:
            probe.node.destroy_node()
            rclpy.shutdown()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--window", type=float, default=5.0, help="seconds per window")
    ap.add_argument("--cycles", type=int, default=6)
    ap.add_argument("--max-rate-hz", type=float, default=100.0)
    ap.add_argument("--separate", action="store_true",
                    help="simulator and controller as processes of their own")
    args = ap.parse_args()
    args.nodes = ("sim", "controller") if args.separate else ("stage",)
    base = without_view(args)
    viewed = with_view(args)
    ref = statistics.median(r[0] for r in base)
    ref_us = statistics.median(r[1] for r in base)
    idle = viewed["no subscription"]
    ref2 = statistics.median(r[0] for r in idle)
    ref2_us = statistics.median(r[3] for r in idle)
    print(f"\nmax_rate_hz {args.max_rate_hz:g}; medians of {args.cycles} windows of "
          f"{args.window:g} s; changes against no view / against the view's own "
          "no-subscription windows:")
    print(f"  {'no view':<40}: {ref:6.0f} samples/s, loop {ref_us:5.1f} us/sample")
    for name, rows in viewed.items():
        rate = statistics.median(r[0] for r in rows)
        msgs = statistics.median(r[1] for r in rows)
        cpu = statistics.median(r[2] for r in rows)
        us = statistics.median(r[3] for r in rows)
        print(f"  {name:<40}: {rate:6.0f} samples/s ({(rate / ref - 1) * 100:+5.1f}% / "
              f"{(rate / ref2 - 1) * 100:+5.1f}%), loop {us:5.1f} us/sample "
              f"({(us / ref_us - 1) * 100:+5.1f}% / {(us / ref2_us - 1) * 100:+5.1f}%), "
              f"{msgs:4.0f} msg/s forwarded, view CPU {cpu * 100:4.1f}%")
    return 0


if __name__ == "__main__":
    sys.exit(main())
