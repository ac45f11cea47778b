#!/usr/bin/env python3
"""Benchmark of the 5 kHz loop through the ROS graph, the arrangements side by side.

Starts the stage on a private domain (localhost only) as the composed process
(nctf_bringup stage_container) or as separate simulator and controller processes, puts
the controller in NCTF mode holding position, and reads the simulator's stage/timing:
- lockstep: samples per wall second as a multiple of real time (5000 samples/s = 1.00x),
  without and with the recorder taking every sample;
- realtime, with the recorder on: "late" is every tick k at which the answer to sample
  k-1 was not there (TimingStats.missing_commands: whether it came later or never), and
  the watchdog trips.
Then five realtime open-loop runs on the composed stage against lockstep's alpha and K.
The last line reads
`bench_graph: lockstep composed X.XXx, composed+recording X.XXx, lockstep separate X.XXx,
realtime composed late P.PP% trips N, realtime separate late P.PP% trips N`.
The machine's steal time and load move these figures from run to run: compare the
arrangements within one run. Run with the project's environment (source scripts/env.sh).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import rclpy
from ballscrew_sim.plant import BallscrewPlant
from nctf_bringup.client import GraphClient
from nctf_bringup.graph import Graph
from nctf_controller import experiments as ex
from nctf_controller.in_process_stage import InProcessStage
from nctf_msgs.msg import TimingStats
from nctf_msgs.srv import (
    LoadNct,
    RunOpenLoop,
    SetControllerMode,
    StartRecording,
    StopRecording,
)

NCTF_HOLD = (
    (LoadNct, "controller/load_nct",
     LoadNct.Request(error_m=[1e-3], error_rate_m_s=[0.505], alpha_per_s=505.0)),
    (SetControllerMode, "controller/set_mode",
     SetControllerMode.Request(mode="nctf", set_gains=True, kp_a_s_per_m=962.0,
                               ki_a_per_m=1.27e5, antiwindup=True)),
)
"""The paper's NCT slope and compensator C gains, holding the table where it is."""
NODES = {"composed": ("stage",), "separate": ("sim", "controller")}


@dataclass
class Result:
    reports: list[TimingStats]
    recorded: str = ""

    def real_time_factor(self) -> float:
        r = self.reports[2:]  # the first reports include start-up
        return sum(x.real_time_factor for x in r) / len(r) if r else float("nan")

    def late(self) -> tuple[int, int, int]:
        """(ticks, ticks without the answer to the previous sample, watchdog trips)."""
        first, last = self.reports[1], self.reports[-1]
        return (last.samples - first.samples, last.missing_commands - first.missing_commands,
                last.watchdog_trips - first.watchdog_trips)


def _call(node, srv, name: str, req, timeout_s: float = 20.0):
    cli = node.create_client(srv, name)
    if not cli.wait_for_service(timeout_sec=timeout_s):
        raise RuntimeError(f"{name} not available")
    fut = cli.call_async(req)
    rclpy.spin_until_future_complete(node, fut, timeout_sec=timeout_s)
    if not fut.done() or not fut.result().success:
        raise RuntimeError(f"{name}: {fut.result().message if fut.done() else 'no answer'}")
    return fut.result()


def measure(arrangement: str, time_mode: str, seconds: float, record: bool) -> Result:
    nodes = NODES[arrangement] + (("recorder",) if record and arrangement == "separate"
                                  else ())
    with tempfile.TemporaryDirectory() as tmp, \
            Graph("auto", nodes=nodes, time_mode=time_mode, run_dir=Path(tmp) / "run") as g:
        rclpy.init(domain_id=g.domain)
        node = rclpy.create_node("bench_graph")
        try:
            reports: list[TimingStats] = []
            node.create_subscription(TimingStats, "stage/timing", reports.append, 100)
            for srv, name, req in NCTF_HOLD:
                _call(node, srv, name, req)
            if record:
                _call(node, StartRecording, "recorder/start",
                      StartRecording.Request(bag_path=str(Path(tmp) / "bag")))
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                rclpy.spin_once(node, timeout_sec=0.05)
            text = ""
            if record:
                text = _call(node, StopRecording, "recorder/stop",
                             StopRecording.Request(), timeout_s=60.0).message
            return Result(reports, text)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()


def realtime_open_loops(runs: int = 5) -> list[str]:
    """The standard open-loop run (6 A for 0.2 s, 1.5 s recorded) `runs` times on the
    realtime composed stage, each against the same run in lockstep on the in-process
    core. Each run warms the stage a little (its friction energy), which the lockstep
    run, from the cold stage, does not: K drifts up by about 1.5% a run for that."""
    lock = ex.open_loop_experiment(InProcessStage(BallscrewPlant()), 6.0, 0.2, 1.5)
    out = []
    with Graph("auto", nodes=("stage", "tuner"), time_mode="realtime") as g:
        client = GraphClient(g.domain)
        try:
            for i in range(runs):
                r = client.call(RunOpenLoop, "tuner/run_open_loop", RunOpenLoop.Request(
                    current_a=6.0, duration_s=0.2, record_s=1.5), 120)
                out.append(f"realtime open loop {i + 1}: alpha {r.alpha_per_s:.1f} 1/s "
                           f"({r.alpha_per_s / lock.alpha - 1:+.2%} against lockstep), "
                           f"K {r.k_m_per_a_s * 1e3:.2f} mm/(A s) "
                           f"({r.k_m_per_a_s / lock.K - 1:+.2%}); {r.message}")
        finally:
            client.close()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lockstep-s", type=float, default=15.0)
    ap.add_argument("--realtime-s", type=float, default=60.0)
    args = ap.parse_args()
    rtf: dict[str, float] = {}
    for label, arrangement, record in (("lockstep composed", "composed", False),
                                       ("composed+recording", "composed", True),
                                       ("lockstep separate", "separate", False)):
        res = measure(arrangement, "lockstep", args.lockstep_s, record)
        rtf[label] = res.real_time_factor()
        lat = res.reports[-1].mean_command_latency_s * 1e6
        print(f"{label}: {rtf[label]:.2f}x real time, mean state->command {lat:.0f} us"
              + (f"; {res.recorded}" if res.recorded else ""), flush=True)
    late: dict[str, tuple[float, int]] = {}
    for arrangement in ("composed", "separate"):
        res = measure(arrangement, "realtime", args.realtime_s, True)
        ticks, missing, trips = res.late()
        late[arrangement] = (100.0 * missing / max(ticks, 1), trips)
        print(f"realtime {arrangement} (recording): {ticks} ticks, {missing} without the "
              f"answer to the previous sample, watchdog trips {trips}; {res.recorded}",
              flush=True)
    for line in realtime_open_loops():
        print(line, flush=True)
    print(f"bench_graph: lockstep composed {rtf['lockstep composed']:.2f}x, "
          f"composed+recording {rtf['composed+recording']:.2f}x, "
          f"lockstep separate {rtf['lockstep separate']:.2f}x, "
          f"realtime composed late {late['composed'][0]:.2f}% trips {late['composed'][1]}, "
          f"realtime separate late {late['separate'][0]:.2f}% trips {late['separate'][1]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
