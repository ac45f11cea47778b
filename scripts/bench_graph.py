#!/usr/bin/env python3
"""Benchmark: lockstep rate through the ROS graph, and realtime late-command fraction.

Starts the simulator and the controller as separate processes on a private domain
(localhost only), puts the controller in NCTF mode holding position, and reads the
simulator's stage/timing reports: lockstep samples per wall second and the ratio to
real time (5 kHz); realtime late and missing commands over a 10 s run at 5 kHz.
Run with the project's environment: source scripts/env.sh first.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import rclpy  # noqa: E402
from graph_helpers import Graph  # noqa: E402
from nctf_msgs.msg import TimingStats  # noqa: E402
from nctf_msgs.srv import LoadNct, SetControllerMode  # noqa: E402


def measure(time_mode: str, seconds: float, executor: str) -> list[TimingStats]:
    with Graph("auto", nodes=("sim", "controller"), time_mode=time_mode,
               extra_env={"NCTF_EXECUTOR": executor}) as graph:
        os.environ["ROS_DOMAIN_ID"] = str(graph.domain)
        rclpy.init()
        node = rclpy.create_node("bench_graph")
        try:
            return _collect(node, seconds)
        finally:
            node.destroy_node()
            rclpy.shutdown()


def _collect(node, seconds: float) -> list[TimingStats]:
    reports: list[TimingStats] = []
    node.create_subscription(TimingStats, "stage/timing", reports.append, 100)
    for srv, name, req in (
        (LoadNct, "controller/load_nct",
         LoadNct.Request(error_m=[1e-3], error_rate_m_s=[0.505], alpha_per_s=505.0)),
        (SetControllerMode, "controller/set_mode",
         SetControllerMode.Request(mode="nctf", set_gains=True, kp_a_s_per_m=962.0,
                                   ki_a_per_m=1.27e5, antiwindup=True)),
    ):
        cli = node.create_client(srv, name)
        if not cli.wait_for_service(timeout_sec=20):
            raise RuntimeError(f"{name} not available")
        fut = cli.call_async(req)
        rclpy.spin_until_future_complete(node, fut, timeout_sec=10)
        if not fut.done() or not fut.result().success:
            raise RuntimeError(f"{name}: {fut.result().message if fut.done() else 'no answer'}")
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.05)
    return reports


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--executor", default="events", choices=("events", "single"))
    args = ap.parse_args()
    rep = measure("lockstep", args.seconds, args.executor)
    if len(rep) < 3:
        print("lockstep: too few timing reports", rep)
        return 1
    b = rep[-1]
    rtf = sum(r.real_time_factor for r in rep[2:]) / max(1, len(rep) - 2)
    print(f"lockstep ({args.executor} executor): {rtf * 5000:.0f} samples/s = "
          f"{rtf:.2f} x real time; mean state->command latency "
          f"{b.mean_command_latency_s * 1e6:.0f} us")
    rep = measure("realtime", args.seconds, args.executor)
    first, last = rep[1], rep[-1]
    n = last.samples - first.samples
    late = last.late_commands - first.late_commands
    missing = last.missing_commands - first.missing_commands
    print(f"realtime ({args.executor} executor): {n} samples, late {late} "
          f"({late / max(n, 1) * 100:.2f}%), missing {missing} ({missing / max(n, 1) * 100:.2f}%), "
          f"watchdog trips {last.watchdog_trips - first.watchdog_trips}; command latency "
          f"mean {last.mean_command_latency_s * 1e6:.0f} us, max "
          f"{last.max_command_latency_s * 1e3:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
