#!/usr/bin/env python3
"""Recorder benchmark: sustained message rate and bag bytes per second of stage time.

    source scripts/env.sh && python scripts/bench_recorder.py [--samples N] [--domain D]

1. writer core alone (nctf_bringup.bag.writer.BagWriter, pre-serialized messages of the
   graph's 5 kHz mix): messages/s and bytes per stage second, zstd and lz4;
2. the recorder node fed over DDS by nctf_bringup.synthetic_graph (a separate process with the
   graph's topics), once as fast as the publisher can go and once paced at 5 kHz:
   messages/s through DDS into the bag, the recorder's lag behind the publisher, and
   the messages lost (published minus recorded, per topic).
Needs the workspace built (scripts/setup.sh). Processes it starts run in their own
session with a deadline and are stopped by PID.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

T = 0.2e-3


def bench_writer(samples: int, tmp: Path) -> None:
    from nctf_bringup.bag.reader import BagReader
    from nctf_bringup.bag.synthetic import write_step_bag  # builds real CDR of every project type
    from nctf_bringup.bag.writer import BagWriter

    src = tmp / "src"
    write_step_bag(src, n=samples)
    msgs = [(m.topic, m.type, m.data) for m in BagReader(src).messages()]
    for comp in ("zstd", "lz4"):
        dst = tmp / f"w_{comp}"
        t0 = time.perf_counter()
        with BagWriter(dst, compression=comp) as w:
            ids = {}
            for topic, typ, _d in msgs:
                if topic not in ids:
                    ids[topic] = w.add_topic(topic, typ)
            for topic, _t, data in msgs:
                w.write(ids[topic], data)
        dt = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in dst.iterdir())
        stage_s = samples * T
        print(f"writer core {comp:>4}: {len(msgs) / dt:10.0f} msg/s, "
              f"{size / stage_s / 1e3:8.1f} kB per stage second "
              f"({len(msgs)} messages, {stage_s:.1f} s of stage time)")


def _start(cmd: list[str], env: dict, log: Path) -> subprocess.Popen:
    fh = open(log, "wb")  # noqa: SIM115 - owned by the child
    return subprocess.Popen(["timeout", "-s", "KILL", "300", *cmd], env=env, stdout=fh,
                            stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True)


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


def bench_node(samples: int, rate: float, domain: int, tmp: Path) -> None:
    from nctf_bringup.bag.reader import BagReader

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))  # discovery as scripts/env.sh set it
    lib = REPO / "ros2_ws" / "install" / "nctf_bringup" / "lib" / "nctf_bringup"
    bag = tmp / f"node_{int(rate)}"
    rec = _start([str(lib / "recorder_node")], env, tmp / f"rec_{int(rate)}.log")
    try:
        out = subprocess.run(
            ["timeout", "-s", "KILL", "200", sys.executable, "-m",
             "nctf_bringup.synthetic_graph", "--samples", str(samples), "--rate", str(rate),
             "--record", str(bag), "--timeout", "180"],
            env=env, capture_output=True, text=True, timeout=210, start_new_session=True)
    finally:
        _stop(rec)
    if out.returncode != 0:
        print(f"publisher failed: {out.stderr[-2000:]}")
        return
    rep = json.loads(out.stdout.strip().splitlines()[-1])
    got = {n: t.message_count for n, t in BagReader(bag).topics.items()}
    lost = {n: c - got.get(n, 0) for n, c in rep["published"].items()}
    total = sum(rep["published"].values())
    size = sum(f.stat().st_size for f in bag.iterdir() if f.is_file())
    label = "as fast as possible" if rate <= 0 else f"paced {rate:.0f} Hz"
    print(f"recorder node, {label}: publisher {rep['rate_achieved_hz']:.0f} samples/s; "
          f"{total / rep['acked_s']:.0f} msg/s into the recorder (all acknowledged after "
          f"{rep['acked_s']:.2f} s, publishing took {rep['wall_s']:.2f} s); "
          f"{size / (samples * T) / 1e3:.1f} kB per stage second; "
          f"publish retries (backpressure) {rep['publish_retries']}; "
          f"lost {sum(lost.values())} {lost if any(lost.values()) else ''}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=25000, help="stage samples (5 kHz)")
    ap.add_argument("--domain", type=int, default=random.randint(100, 199))
    ap.add_argument("--skip-node", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        bench_writer(args.samples, tmp)
        if not args.skip_node:
            bench_node(args.samples, 0.0, args.domain, tmp)
            bench_node(args.samples, 5000.0, args.domain, tmp)
    return 0


if __name__ == "__main__":
    sys.exit(main())
