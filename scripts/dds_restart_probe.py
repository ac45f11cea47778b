#!/usr/bin/env python3
"""How long a subscriber that replaces a SIGKILLed one takes to hear a 5 kHz publisher:
the situation of the restarted controller and of the tests' new clients, reduced to two
small processes, for the lost-path mode of docs/faults.md.

    source scripts/env.sh
    python scripts/dds_restart_probe.py --depth 25000 --runs 20     # STREAM_QOS's depth
    python scripts/dds_restart_probe.py --depth 100 --runs 20

One publisher (std_msgs/UInt64 at 5 kHz, reliable, KEEP_LAST --depth) runs throughout.
Each run starts a subscriber, lets it hear the stream for --hold-s, SIGKILLs it, and at
once starts a new one (it gets the same participant id, so the same ports), which listens
up to --listen-s for its first message. Prints each replacement's time to its first
message and how many heard nothing. So far it has not reproduced a replacement that hears
nothing for good (docs/faults.md has the runs); it measures the discovery delay a
replacement sees. Every process runs in its own session on --domain (localhost
discovery) and is stopped by PID.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

PUBLISHER = """
import sys, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt64
rclpy.init()
n = Node("probe_pub")
p = n.create_publisher(UInt64, "probe", QoSProfile(
    depth=int(sys.argv[1]), reliability=ReliabilityPolicy.RELIABLE))
k = [0]
def tick():
    k[0] += 1
    p.publish(UInt64(data=k[0]))
n.create_timer(2e-4, tick)
rclpy.spin(n)
"""

SUBSCRIBER = """
import sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt64
rclpy.init()
n = Node("probe_sub")
got = []
n.create_subscription(UInt64, "probe", got.append, QoSProfile(depth=int(sys.argv[3]),
    reliability=ReliabilityPolicy[sys.argv[4]]))
t0 = time.monotonic()
while time.monotonic() - t0 < float(sys.argv[1]):
    rclpy.spin_once(n, timeout_sec=0.05)
    if got and sys.argv[2] == "first":
        print(f"{time.monotonic() - t0:.2f}", flush=True)
        break
else:
    print("silent", flush=True)
"""


def spawn(code: str, *args: str, out=subprocess.DEVNULL) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", code, *args], stdout=out,
                            stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                            start_new_session=True, text=True)


def stop(p: subprocess.Popen, sig: int = signal.SIGTERM) -> None:
    if p.poll() is None:
        os.kill(p.pid, sig)
    try:
        p.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.kill(p.pid, signal.SIGKILL)
        p.wait()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--depth", type=int, default=25000, help="publisher history depth")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--hold-s", type=float, default=2.5, help="first subscriber's time")
    ap.add_argument("--listen-s", type=float, default=10.0,
                    help="how long the replacement listens")
    ap.add_argument("--domain", type=int, default=176, help="ROS_DOMAIN_ID to use")
    ap.add_argument("--best-effort", action="store_true",
                    help="subscribers best effort, one deep (the realtime controller's "
                         "stage/state); default reliable, ten deep")
    args = ap.parse_args()
    reader = ("1", "BEST_EFFORT") if args.best_effort else ("10", "RELIABLE")
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    pub = spawn(PUBLISHER, str(args.depth))
    firsts: list[float] = []
    silent = 0
    try:
        time.sleep(2.0)
        for i in range(args.runs):
            held = spawn(SUBSCRIBER, str(args.hold_s + 60), "hold", *reader)
            time.sleep(args.hold_s)
            stop(held, signal.SIGKILL)
            new = spawn(SUBSCRIBER, str(args.listen_s), "first", *reader,
                        out=subprocess.PIPE)
            try:
                line = new.communicate(timeout=args.listen_s + 30)[0].strip()
            except subprocess.TimeoutExpired:
                stop(new, signal.SIGKILL)
                line = "silent"
            if line == "silent" or not line:
                silent += 1
                print(f"run {i + 1}: heard nothing in {args.listen_s:g} s", flush=True)
            else:
                firsts.append(float(line))
    finally:
        stop(pub)
    firsts.sort()
    print(f"depth {args.depth}, {reader[1].lower()} readers: {silent} of {args.runs} "
          f"replacements heard nothing in {args.listen_s:g} s; the others' first message after "
          + (f"{firsts[0]:.2f} to {firsts[-1]:.2f} s (median {firsts[len(firsts) // 2]:.2f})"
             if firsts else "-"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
