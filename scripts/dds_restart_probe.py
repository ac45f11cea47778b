#!/usr/bin/env python3
"""How long a subscriber that replaces a SIGKILLed one takes to hear a 5 kHz publisher,
and what subscribers that stay up beside it hear meanwhile: the situation of the
restarted controller and of the tests' clients, reduced to small processes (docs/faults.md,
"The DDS set-up these rest on").

    source scripts/env.sh
    python scripts/dds_restart_probe.py --runs 30 --observers 2      # the streams' default depth
    python scripts/dds_restart_probe.py --runs 30 --observers 2 --depth 25000

One publisher (std_msgs/UInt64 at 5 kHz, reliable, KEEP_LAST --depth) runs throughout,
and --observers subscribers listen throughout, each reporting every gap longer than
--gap-s between the messages it heard. Each run starts a subscriber, lets it hear the
stream for --hold-s, SIGKILLs it, and at once starts a new one (it gets the same
participant id, so the same ports), which listens up to --listen-s for its first message.
Prints each replacement's time to its first message, how many heard nothing, and the
observers' gaps. Every process runs in its own session on --domain, with the discovery
scripts/env.sh set up (NCTF_DISCOVERY), and is stopped by PID.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time

from nctf_common.qos import STREAM_DEPTH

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


OBSERVER = """
import signal, sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt64
rclpy.init()
n = Node("probe_observer")
last = [None]
gaps = []
def got(_):
    now = time.monotonic()
    if last[0] is not None and now - last[0] > float(sys.argv[1]):
        gaps.append(now - last[0])
    last[0] = now
n.create_subscription(UInt64, "probe", got, QoSProfile(depth=int(sys.argv[2]),
    reliability=ReliabilityPolicy[sys.argv[3]]))
stop = []
signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
while not stop:
    rclpy.spin_once(n, timeout_sec=0.05)
silent_end = time.monotonic() - last[0] if last[0] is not None else -1.0
print(" ".join(f"{g:.2f}" for g in gaps) + f"|{silent_end:.2f}", flush=True)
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
    ap.add_argument("--depth", type=int, default=STREAM_DEPTH,
                    help="publisher history depth (default: the nodes' stream_depth default)")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--hold-s", type=float, default=2.5, help="first subscriber's time")
    ap.add_argument("--listen-s", type=float, default=10.0,
                    help="how long the replacement listens")
    ap.add_argument("--domain", type=int, default=176, help="ROS_DOMAIN_ID to use")
    ap.add_argument("--best-effort", action="store_true",
                    help="subscribers best effort, one deep (the realtime controller's "
                         "stage/state); default reliable, ten deep")
    ap.add_argument("--observers", type=int, default=0,
                    help="subscribers that stay up throughout; their gaps are reported")
    ap.add_argument("--gap-s", type=float, default=1.0,
                    help="an observer reports every gap between messages longer than this")
    args = ap.parse_args()
    reader = ("1", "BEST_EFFORT") if args.best_effort else ("10", "RELIABLE")
    os.environ["ROS_DOMAIN_ID"] = str(args.domain)
    # a SIGTERM ends the probe through the finally below, which stops its processes
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))
    pub = spawn(PUBLISHER, str(args.depth))
    observers = [spawn(OBSERVER, str(args.gap_s), *reader, out=subprocess.PIPE)
                 for _ in range(args.observers)]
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
        reports = []
        for obs in observers:
            stop(obs)
            reports.append((obs.stdout.read() if obs.stdout else "").strip())
        stop(pub)
    for k, rep in enumerate(reports):
        gaps, _, end = rep.partition("|")
        print(f"observer {k + 1}: gaps over {args.gap_s:g} s: {gaps or 'none'}; "
              f"silent for the last {end or '?'} s" if rep else
              f"observer {k + 1}: no report (it died)")
    firsts.sort()
    print(f"depth {args.depth}, {reader[1].lower()} readers: {silent} of {args.runs} "
          f"replacements heard nothing in {args.listen_s:g} s; the others' first message after "
          + (f"{firsts[0]:.2f} to {firsts[-1]:.2f} s (median {firsts[len(firsts) // 2]:.2f})"
             if firsts else "-"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
