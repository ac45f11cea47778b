"""Synthetic stand-in for the sim + controller + tuner graph: a load for the recorder
(its tests and scripts/bench_recorder.py) that knows every message it sent.

python -m nctf_bringup.synthetic_graph --samples N [--rate HZ] [--record BAG] [--timeout S]
python -m nctf_bringup.synthetic_graph --stop-only   (call recorder/stop, print the response)

Publishes, per sample k (sample_index = first_index + k, stamp = sample_index * 0.2 ms):
/stage/state, /stage/truth, /stage/current_command, /controller/state; /clock every 5th
sample (1 kHz); /stage/timing every 500th (10 Hz); /reference and a "step" experiment
(ExperimentMarker start/stop around a synthetic step response, quantised to 1.24 nm,
whose live metrics are computed here with nctf_controller.metrics.step_metrics, as the
tuner does, and put in result_yaml). Pacing: HZ samples per second of wall time (0: as
fast as possible). With --record it calls recorder/start before and recorder/stop after,
as the tuner does around an experiment. Prints one JSON line: published counts per
topic, first/last sample_index, the live metrics and the recorder's stop response.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time

import numpy as np
import rclpy
import yaml
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .bag.synthetic import (
    STEP_BAND_M,
    STEP_HEIGHT_M,
    STEP_X0_M,
    T,
    stamp,
    step_parameters,
    step_signal,
)

STREAMS = ("/stage/state", "/stage/truth", "/stage/current_command", "/controller/state")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--rate", type=float, default=5000.0)
    ap.add_argument("--first-index", type=int, default=1000)
    ap.add_argument("--record", default="")
    ap.add_argument("--timeout", type=float, default=60.0)
    ap.add_argument("--depth", type=int, default=0, help="0: KEEP_ALL, N: KEEP_LAST N")
    ap.add_argument("--stop-only", action="store_true",
                    help="only call recorder/stop and print its response")
    args = ap.parse_args()

    from nctf_controller.metrics import step_metrics
    from nctf_msgs.msg import (
        ControllerState,
        CurrentCommand,
        ExperimentMarker,
        PositionReference,
        StageState,
        StageTruth,
        TimingStats,
    )
    from nctf_msgs.srv import StartRecording, StopRecording
    from rosgraph_msgs.msg import Clock

    rclpy.init()
    node = Node("synthetic_graph")
    # KEEP_ALL: a reliable KEEP_LAST writer drops unacknowledged samples once its depth
    # is exceeded, so a recorder lagging by more than `depth` samples would lose them.
    # KEEP_ALL makes a lagging reader slow the writer down instead (the graph's
    # publishers must do the same for a lossless recording).
    # Fast DDS blocks a KEEP_ALL write for max_blocking_time (100 ms) and then fails it
    # (rclpy raises RCLError): publish() below retries, which is the backpressure a
    # lockstep sim would feel. --depth N > 0 uses KEEP_LAST N instead (no blocking,
    # loss once the recorder lags by more than N samples).
    rel = QoSProfile(history=HistoryPolicy.KEEP_ALL if args.depth <= 0
                     else HistoryPolicy.KEEP_LAST, depth=max(args.depth, 1),
                     reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    types = {"/stage/state": StageState, "/stage/truth": StageTruth,
             "/stage/current_command": CurrentCommand, "/controller/state": ControllerState,
             "/clock": Clock, "/stage/timing": TimingStats, "/reference": PositionReference}
    pubs = {t: node.create_publisher(c, t, rel) for t, c in types.items()}
    pubs["/experiment_markers"] = node.create_publisher(ExperimentMarker,
                                                        "/experiment_markers", latched)
    count = dict.fromkeys(pubs, 0)
    retries = 0
    from rclpy.impl.implementation_singleton import rclpy_implementation as _impl

    def publish(topic: str, msg) -> None:
        nonlocal retries
        while True:
            try:
                pubs[topic].publish(msg)
                count[topic] += 1
                return
            except _impl.RCLError:  # KEEP_ALL history full for 100 ms: reader lags
                retries += 1
                if time.monotonic() > deadline:
                    raise
    deadline = time.monotonic() + args.timeout

    def spin_until(cond, what: str) -> None:
        while not cond():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out waiting for {what}")
            rclpy.spin_once(node, timeout_sec=0.01)

    def call(client, request, what: str):
        spin_until(lambda: client.service_is_ready(), what)
        fut = client.call_async(request)
        spin_until(fut.done, f"response of {what}")
        return fut.result()

    if args.stop_only:
        r = call(node.create_client(StopRecording, "recorder/stop"),
                 StopRecording.Request(), "recorder/stop")
        print(json.dumps({"stop": {"success": r.success, "message": r.message,
                                   "bag_path": r.bag_path,
                                   "message_count": r.message_count}}), flush=True)
        return 0
    # The recorder's subscriptions must be matched before the first message.
    spin_until(lambda: all(p.get_subscription_count() > 0 for p in pubs.values()),
               "recorder subscriptions")
    stop_resp = None
    if args.record:
        r = call(node.create_client(StartRecording, "recorder/start"),
                 StartRecording.Request(bag_path=args.record), "recorder/start")
        if not r.success:
            print(f"recorder/start refused: {r.message}", file=sys.stderr)
            return 1

    n, k0 = args.samples, args.first_index
    x0, h, band = STEP_X0_M, STEP_HEIGHT_M, STEP_BAND_M
    n_lead = min(100, n // 10)
    run_n = n - 2 * n_lead
    x = np.full(n, x0)
    x[n_lead:n_lead + run_n] = step_signal(run_n, x0, h, seed=1)
    x[n_lead + run_n:] = x[n_lead + run_n - 1]
    ref = np.full(n, x0)
    ref[n_lead:] = x0 + h
    run_pos = x[n_lead:n_lead + run_n]
    live = step_metrics(np.arange(run_n) * T, run_pos, run_pos[0], run_pos[0] + h, band_m=band,
                        saturated=np.zeros(run_n, dtype=bool))  # StageState's default
    live_d = json.loads(json.dumps(dataclasses.asdict(live)))  # tuples -> lists, as YAML

    st, tr, cc, cs = StageState(), StageTruth(), CurrentCommand(), ControllerState()
    clk, tim, mk = Clock(), TimingStats(), ExperimentMarker()

    def marker(phase: str, idx: int) -> None:
        mk.experiment, mk.run_id, mk.phase = "step", "step-1", phase
        stamp(mk.header.stamp, idx)
        mk.parameters_yaml = yaml.safe_dump(step_parameters(k0 + n_lead, run_n))
        mk.result_yaml = yaml.safe_dump(live_d) if phase == "stop" else ""
        mk.success = phase == "stop"
        publish("/experiment_markers", mk)

    t_start = time.monotonic()
    for k in range(n):
        idx = k0 + k
        if args.rate > 0:
            due = t_start + k / args.rate
            while (left := due - time.monotonic()) > 0:
                if left > 0.0015:  # sleep when well ahead, spin the last bit
                    time.sleep(left - 0.001)
        if k == n_lead:
            r = PositionReference(position_m=x0 + h)
            stamp(r.header.stamp, idx)
            publish("/reference", r)
            marker("start", idx)
        for m in (st, tr, cc, cs):
            stamp(m.header.stamp, idx)
            m.sample_index = idx
        st.position_m = float(x[k])
        st.current_a = cc.current_a = cs.command_a = 0.001 * (k % 100)
        tr.table_position_m = float(x[k])
        cs.reference_m = float(ref[k])
        cs.position_m = float(x[k])
        cs.error_m = float(ref[k] - x[k])
        for topic, m in zip(STREAMS, (st, tr, cc, cs), strict=True):
            publish(topic, m)
        if idx % 5 == 0:
            stamp(clk.clock, idx)
            publish("/clock", clk)
        if idx % 500 == 0:
            stamp(tim.header.stamp, idx)
            tim.samples = idx
            publish("/stage/timing", tim)
        if k == n_lead + run_n - 1:
            marker("stop", idx)
    wall = time.monotonic() - t_start
    # Reliable delivery is only complete once the readers acknowledged: a publisher that
    # exits earlier takes its unsent history with it.
    from rclpy.duration import Duration

    for p in pubs.values():
        left = max(0.1, deadline - time.monotonic())
        if not p.wait_for_all_acked(Duration(seconds=left)):
            raise TimeoutError(f"{p.topic_name}: messages not acknowledged in time")
    acked_s = time.monotonic() - t_start
    if args.record:
        r = call(node.create_client(StopRecording, "recorder/stop"),
                 StopRecording.Request(), "recorder/stop")
        stop_resp = {"success": r.success, "message": r.message, "bag_path": r.bag_path,
                     "message_count": r.message_count}
    print(json.dumps({"published": count, "first_index": k0, "last_index": k0 + n - 1,
                      "wall_s": wall, "acked_s": acked_s, "publish_retries": retries,
                      "rate_achieved_hz": n / wall if wall > 0 else None,
                      "live_step": live_d, "stop": stop_resp}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
