#!/usr/bin/env python3
"""Soak run: repeated steps in lockstep with recording on, for a long stretch of stage time.

    source scripts/env.sh
    python scripts/soak.py --stage-seconds 600        # the 10-minute soak (issue 8)
    python scripts/soak.py --stage-seconds 20 --json  # the short version the tests run

Starts the graph (the composed stage and the tuner; --separate: simulator, controller,
tuner and recorder as processes of their own) on a private domain, puts the controller
in NCTF mode, records every topic and steps the reference between two positions every
--step-s of stage time. Prints, per process, the resident memory
(VmRSS) after the first 10 % of the run (warm-up: imports, DDS pools, first bag chunks)
and at the end; the messages the simulator and controller published (one per sample and
topic, from the sample indices) against those in the bag, with any gap; and the bag's
size against the prediction (recorded stage seconds x --predict-kb-per-s, measured
once with a 20 s soak: a long soak checks the size grows linearly with stage time).
The last line with --json is all of it as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

from nctf_bringup.graph import Graph
from nctf_bringup.stage_clock import StageClock

PER_SAMPLE = ("/stage/state", "/stage/truth", "/stage/current_command", "/controller/state")


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return -1


def check_bag(bag: Path) -> dict:
    from nctf_bringup.bag.reader import BagReader
    from nctf_common.cdr import sample_index

    r = BagReader(bag)
    out = {"problems": r.problems, "topics": {}}
    for topic in PER_SAMPLE:
        first = last = prev = None
        n = gaps = dup = 0
        for m in r.messages([topic]):
            k = sample_index(m.data)
            if first is None:
                first = k
            elif k != prev + 1:
                if k <= prev:
                    dup += 1
                else:
                    gaps += k - prev - 1
            prev = last = k
            n += 1
        out["topics"][topic] = {"count": n, "first": first, "last": last,
                                "missing_in_range": gaps, "out_of_order": dup}
    # /clock: one per clock_every (5) samples; sample index from the stamp
    ks = sorted(round((int.from_bytes(m.data[4:8], "little", signed=True)
                       + int.from_bytes(m.data[8:12], "little") * 1e-9) / 2e-4)
                for m in r.messages(["/clock"]))
    steps = {b - a for a, b in zip(ks, ks[1:], strict=False)}
    out["topics"]["/clock"] = {
        "count": len(ks), "first": ks[0] if ks else None, "last": ks[-1] if ks else None,
        "missing_in_range": sum((b - a) // 5 - 1 for a, b in zip(ks, ks[1:], strict=False)
                                if b - a > 5),
        "out_of_order": sum(1 for a, b in zip(ks, ks[1:], strict=False) if b <= a),
        "every": sorted(steps)[:3]}
    out["counts"] = {t: s.message_count for t, s in r.topics.items()}
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stage-seconds", type=float, default=600.0)
    ap.add_argument("--step-s", type=float, default=0.2, help="stage time between steps")
    ap.add_argument("--step-m", type=float, default=1e-6)
    ap.add_argument("--predict-kb-per-s", type=float, default=1085.0,
                    help="bag kB per stage second: measured by a 20 s soak (these four "
                         "per-sample topics with real plant and controller values, zstd; "
                         "the recorder benchmark's synthetic stream compresses to ~580)")
    ap.add_argument("--out", type=Path, default=None, help="folder for the bag and logs")
    ap.add_argument("--keep-bag", action="store_true")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--separate", action="store_true",
                    help="simulator, controller and recorder as processes of their own "
                         "(default: the composed stage)")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="nctf-soak-"))
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "soak_bag"
    if bag.exists():  # a bag of an earlier soak in the same folder
        shutil.rmtree(bag)

    import rclpy  # noqa: F401  (the ROS environment must be sourced)
    from nctf_bringup.client import GraphClient
    from nctf_msgs.msg import PositionReference
    from nctf_msgs.srv import LoadNct, SetControllerMode, StartRecording, StopRecording

    report: dict = {"stage_seconds": args.stage_seconds}
    with Graph("auto", nodes=("sim", "controller", "tuner", "recorder") if args.separate
               else ("stage", "tuner"), time_mode="lockstep", run_dir=out / "run",
               ready_timeout_s=120) as g:
        pids = {p.spec.key: p.pid for p in g.procs}
        client = GraphClient(g.domain)
        clock = StageClock(g.domain, node_name="soak_clock")
        try:
            client.call(LoadNct, "controller/load_nct", LoadNct.Request(
                error_m=[1e-3], error_rate_m_s=[0.505], alpha_per_s=505.0), 30)
            res = client.call(StartRecording, "recorder/start",
                              StartRecording.Request(bag_path=str(bag)), 30)
            assert res.success, res.message
            res = client.call(SetControllerMode, "controller/set_mode", SetControllerMode.Request(
                mode="nctf", set_gains=True, kp_a_s_per_m=962.0, ki_a_per_m=1.27e5,
                antiwindup=True), 30)
            assert res.success, res.message
            pub = client.node.create_publisher(PositionReference, "reference", 10)
            t0_wall = time.monotonic()
            while clock.t is None:
                clock.poll(0.05)
            t_start = clock.t
            x0 = 10e-3  # the simulator's initial position
            steps = 0
            rss_start = None
            last_print = 0.0
            while True:
                clock.poll(0.02)
                t = clock.t - t_start
                if t >= args.stage_seconds:
                    break
                n = int(t / args.step_s)
                if n >= steps:
                    steps = n + 1
                    pub.publish(PositionReference(position_m=x0 + args.step_m * (steps % 2)))
                if rss_start is None and t >= 0.1 * args.stage_seconds:
                    rss_start = {k: rss_kb(p) for k, p in pids.items()}
                wall = time.monotonic() - t0_wall
                if wall - last_print > 30:
                    last_print = wall
                    print(f"  {t:7.1f} s stage, {wall:6.0f} s wall ({t / wall:.2f}x), "
                          f"RSS " + ", ".join(f"{k} {rss_kb(p) // 1024} MB"
                                              for k, p in pids.items()), flush=True)
            wall = time.monotonic() - t0_wall
            rss_end = {k: rss_kb(p) for k, p in pids.items()}
            stop = client.call(StopRecording, "recorder/stop",
                               StopRecording.Request(bag_path=str(bag)), 120)
            assert stop.success, stop.message
            report.update(wall_s=wall, real_time_factor=(clock.t - t_start) / wall,
                          steps=steps, rss_start_kb=rss_start, rss_end_kb=rss_end,
                          recorder_stop=stop.message, bag_message_count=stop.message_count,
                          sim_samples=clock.timing[-1].samples if clock.timing else None,
                          alive=g.alive())
        finally:
            clock.close()
            client.close()
    report["bag"] = check_bag(bag)
    size = sum(f.stat().st_size for f in bag.iterdir())
    st = report["bag"]["topics"]["/stage/state"]
    recorded_s = (st["last"] - st["first"] + 1) * 2e-4 if st["first"] is not None else 0.0
    predicted = recorded_s * args.predict_kb_per_s * 1e3
    report["recorded_stage_s"] = recorded_s
    report.update(bag_bytes=size, predicted_bytes=predicted, size_ratio=size / predicted)
    if not args.keep_bag:
        shutil.rmtree(bag)

    print(f"soak: {args.stage_seconds:.0f} s of stage time in {report['wall_s']:.0f} s wall "
          f"({report['real_time_factor']:.2f}x real time), {report['steps']} steps")
    print(f"{'process':<12}{'RSS start (MB)':>16}{'RSS end (MB)':>14}{'change':>10}")
    for k in report["rss_end_kb"]:
        a, b = report["rss_start_kb"][k], report["rss_end_kb"][k]
        print(f"{k:<12}{a / 1024:>16.1f}{b / 1024:>14.1f}{(b - a) / 1024:>+9.1f}M")
    print("per-sample topics (published = one per sample from the first to the last "
          "recorded; recorded = in the bag):")
    for t, s in report["bag"]["topics"].items():
        span = (s["last"] - s["first"] + 1) if s["first"] is not None else 0
        if t == "/clock" and span:
            span = (s["last"] - s["first"]) // 5 + 1
        print(f"  {t:<24} published {span:>9}  recorded {s['count']:>9}  "
              f"missing {s['missing_in_range']}  out of order {s['out_of_order']}")
    print(f"bag problems: {report['bag']['problems'] or 'none'}")
    print(f"bag size {size / 1e6:.1f} MB for {recorded_s:.1f} s of recorded stage time, "
          f"predicted {predicted / 1e6:.1f} MB ({args.predict_kb_per_s:g} kB per stage "
          f"second): ratio {report['size_ratio']:.2f}")
    if args.json:
        print(json.dumps(report))
    return 0


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    raise SystemExit(main())
