#!/usr/bin/env python3
"""Benchmark: the control loop's rate without and with the Foxglove view and a client.

Each run starts the simulator and the controller (lockstep, NCTF mode holding position,
as scripts/bench_graph.py) on a private domain, optionally with foxglove_view, and
optionally a WebSocket client (tests/foxglove_client.py) subscribed to the per-sample
topics and the timing reports. It prints, per run, the lockstep samples per wall second
(from the simulator's stage/timing reports), the messages per second the client got per
topic, and the view process's CPU share. Cases alternate (A B C A B C ...) so that load
from elsewhere on the machine spreads over all of them.

    source scripts/env.sh
    python scripts/bench_view.py --seconds 15 --runs 3 [--max-rate-hz 100]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "scripts"))

import rclpy  # noqa: E402
from bench_graph import _collect  # noqa: E402
from foxglove_client import FoxgloveClient  # noqa: E402
from graph_helpers import Graph  # noqa: E402

TOPICS = ("/stage/state", "/stage/current_command", "/controller/state", "/stage/truth",
          "/stage/timing")
CASES = ("no view", "view, no client", "view + 1 client")


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def view_url(g: Graph) -> str:
    import re

    log = next(p.log for p in g.procs if p.spec.key == "view")
    end = time.monotonic() + 30
    while time.monotonic() < end:
        m = re.search(r"Foxglove WebSocket server on (ws://\S+)", log.read_text())
        if m:
            return m.group(1)
        time.sleep(0.1)
    raise RuntimeError(f"the view did not say where it serves: {log}")


def run(case: str, seconds: float, max_rate_hz: float) -> dict:
    view = case != "no view"
    with Graph("auto", nodes=("sim", "controller"), time_mode="lockstep", view=view,
               view_params={"port": 0, "max_rate_hz": max_rate_hz}) as g:
        os.environ["ROS_DOMAIN_ID"] = str(g.domain)
        client = None
        stop = threading.Event()
        counts: dict[str, int] = {}
        if case == "view + 1 client":
            client = FoxgloveClient(view_url(g))
            client.until(lambda: set(TOPICS) <= set(client.got.channels), 30, "channels")
            subs = {client.subscribe(t): t for t in TOPICS}

            def pump() -> None:
                while not stop.is_set():
                    client.pump(0.2)

            reader = threading.Thread(target=pump, daemon=True)
            reader.start()
        view_pid = next((p.pid for p in g.procs if p.spec.key == "view"), None)
        rclpy.init()
        node = rclpy.create_node("bench_view")
        try:
            t0 = time.monotonic()
            c0 = cpu_s(view_pid) if view_pid else 0.0
            n0 = ({t: len(client.got.messages.get(s, [])) for s, t in subs.items()}
                  if client else {})
            reports = _collect(node, seconds)
            wall = time.monotonic() - t0
            cpu = (cpu_s(view_pid) - c0) / wall if view_pid else 0.0
            if client:
                counts = {t: (len(client.got.messages.get(s, [])) - n0[t]) / wall
                          for s, t in subs.items()}
        finally:
            stop.set()
            node.destroy_node()
            rclpy.shutdown()
            if client is not None:
                reader.join(5)
                client.close()
    rep = reports[2:] or reports
    rtf = sum(r.real_time_factor for r in rep) / max(1, len(rep))
    return {"case": case, "samples_s": rtf * 5000, "view_cpu": cpu, "forwarded": counts}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=15.0)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--max-rate-hz", type=float, default=100.0)
    args = ap.parse_args()
    results: dict[str, list[dict]] = {c: [] for c in CASES}
    for i in range(args.runs):
        for case in CASES:
            r = run(case, args.seconds, args.max_rate_hz)
            results[case].append(r)
            fwd = ", ".join(f"{t} {v:.0f}" for t, v in r["forwarded"].items())
            print(f"run {i + 1} {case:<16}: {r['samples_s']:6.0f} samples/s"
                  + (f", view CPU {r['view_cpu'] * 100:.1f}%" if case != "no view" else "")
                  + (f"; forwarded msg/s: {fwd}" if fwd else ""), flush=True)
    base = statistics.median(r["samples_s"] for r in results["no view"])
    print(f"\nmax_rate_hz {args.max_rate_hz:g}, {args.runs} runs of {args.seconds:g} s each:")
    for case in CASES:
        med = statistics.median(r["samples_s"] for r in results[case])
        print(f"  {case:<16}: median {med:6.0f} samples/s ({(med / base - 1) * 100:+.1f}% "
              f"against no view)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
