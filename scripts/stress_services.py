#!/usr/bin/env python3
"""Service calls of every kind into a graph that runs and records at 5 kHz, from plain
rclpy clients (no retry, no renewal): does every call get its answer?

    ./scripts/setup.sh && source scripts/env.sh
    python scripts/stress_services.py --calls 2000

The default graph (the composed stage in realtime, recording to a bag, and the tuner)
takes calls from three kinds of client at once:
- long-lived processes that call round the list of services, half of the calls through
  a client made once, half through a client made for that call;
- fresh processes, each started for a few calls (a new participant, discovered afresh);
- victims: processes that start a tuner experiment and are SIGKILLed while it runs, so
  the tuner answers a client that is gone; each is followed by a tuner/cancel;
- a crowd: processes that all call one quick service (the tuner's get_parameters) as
  fast as it answers. Every response of a service goes to every client's response
  reader, so this is where a shallow client history drops its own answer.
The calls are the graph's own services (stage/*, controller/*, recorder/*, tuner/*) and
the standard parameter services of its nodes. Most are answered at once (refusals
included: an answer is an answer); tuner experiments run for seconds and the tuner
answers "busy" to the ones asked meanwhile. A call not answered within --call-timeout-s
is lost.

The clients use the project's service QoS (nctf_common.qos.service_qos: 1000 deep, as
the project's own clients do); --default-qos gives them rclpy's default (10 deep), with
which a client's response can be dropped when many clients call one service at once.

Last line: `stress_services: N calls, N answered, 0 lost, max latency X.XX s` (the
victims' calls are not among the N; --calls counts the long-lived clients' calls besides
the crowd's). Exit status 0 when none was lost.
"""

from __future__ import annotations

import argparse
import json
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from nctf_bringup.graph import DISCOVERY_MODES, Graph, env_python

STAGE_NODES = ("ballscrew_sim", "nctf_controller", "nctf_recorder", "nctf_tuner")


def calls_table(bag: str) -> dict[str, tuple]:
    """Service name -> (type, request): each kind of call the graph answers."""
    from nctf_msgs.srv import (
        DesignCompensators,
        GetRun,
        LoadNct,
        ResetStage,
        RunOpenLoop,
        RunStep,
        RunUntil,
        SetControllerMode,
        SetFrictionCondition,
        StartRecording,
    )
    from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
    from std_srvs.srv import Trigger

    table = {
        "controller/get_run": (GetRun, GetRun.Request(run_id="stress-unknown")),
        "controller/set_mode": (SetControllerMode, SetControllerMode.Request(mode="idle")),
        "controller/load_nct": (LoadNct, LoadNct.Request(file="/nonexistent/nct.yaml")),
        "stage/set_friction": (SetFrictionCondition,
                               SetFrictionCondition.Request(condition="warm")),
        "stage/run_until": (RunUntil, RunUntil.Request(until_index=1)),
        "stage/release": (Trigger, Trigger.Request()),
        "stage/reset": (ResetStage, ResetStage.Request(position_m=0.01)),
        "recorder/start": (StartRecording, StartRecording.Request(bag_path=bag)),
        "tuner/cancel": (Trigger, Trigger.Request()),
        "tuner/run_step": (RunStep, RunStep.Request(target_m=1.0, duration_s=0.1)),
        "tuner/design_compensators": (DesignCompensators,
                                      DesignCompensators.Request(kpu_a_s_per_mm=-1.0)),
        "tuner/run_open_loop": (RunOpenLoop, RunOpenLoop.Request()),
    }
    for node in STAGE_NODES:
        table[f"{node}/get_parameters"] = (GetParameters,
                                           GetParameters.Request(names=["use_sim_time"]))
        table[f"{node}/list_parameters"] = (ListParameters, ListParameters.Request())
        table[f"{node}/describe_parameters"] = (
            DescribeParameters, DescribeParameters.Request(names=["use_sim_time"]))
    return table


# -- the client processes ---------------------------------------------------------------
def worker(args: argparse.Namespace) -> int:
    """One client process: `--calls` calls, one JSON line each on stdout."""
    import rclpy
    from nctf_common.qos import service_qos
    from rclpy.qos import qos_profile_services_default

    qos = qos_profile_services_default if args.default_qos else service_qos()
    rclpy.init()
    node = rclpy.create_node(f"stress_{args.role}_{args.seed}")
    table = calls_table(args.bag)
    names = args.only or sorted(table)
    rng = random.Random(args.seed)
    kept: dict[str, object] = {}
    try:
        for i in range(args.calls):
            name = names[i % len(names)] if args.role != "victim" else names[0]
            srv_type, request = table[name]
            fresh = args.role != "long" or rng.random() < 0.5
            client = None if fresh else kept.get(name)
            if client is None:
                client = node.create_client(srv_type, name, qos_profile=qos)
                if not fresh:
                    kept[name] = client
            t0 = time.monotonic()
            ready = client.wait_for_service(timeout_sec=args.call_timeout_s)
            future = client.call_async(request) if ready else None
            print(json.dumps({"event": "sent", "name": name}), flush=True)
            while future is not None and not future.done() and \
                    time.monotonic() - t0 < args.call_timeout_s:
                rclpy.spin_once(node, timeout_sec=0.05)
            answered = future is not None and future.done()
            print(json.dumps({"event": "call", "name": name, "role": args.role,
                              "fresh": fresh, "answered": answered,
                              "service_seen": ready,
                              "latency_s": time.monotonic() - t0}), flush=True)
            if fresh:
                node.destroy_client(client)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# -- the supervisor ---------------------------------------------------------------------
class Tally:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.calls: list[dict] = []
        self.victims = 0

    def read(self, popen: subprocess.Popen, sent: threading.Event | None = None) -> None:
        for line in popen.stdout:
            try:
                rec = json.loads(line)
            except ValueError:
                continue
            if rec["event"] == "sent" and sent is not None:
                sent.set()
            elif rec["event"] == "call":
                with self.lock:
                    self.calls.append(rec)


def spawn(graph: Graph, role: str, calls: int, seed: int, bag: str, timeout_s: float,
          only: list[str] | None = None, default_qos: bool = False) -> subprocess.Popen:
    cmd = [env_python(), str(Path(__file__).resolve()), "_worker", "--role", role,
           "--calls", str(calls), "--seed", str(seed), "--bag", bag,
           "--call-timeout-s", str(timeout_s)] + (["--default-qos"] if default_qos else [])
    if only:
        cmd += ["--only", *only]
    return subprocess.Popen(cmd, env=graph.env, stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                            start_new_session=True, text=True)


def supervise(args: argparse.Namespace) -> int:
    run_dir = args.run_dir or Path(tempfile.mkdtemp(prefix="stress_services-"))
    bag = str(run_dir / "bag")
    graph = Graph(args.domain, time_mode="realtime", discovery=args.discovery,
                  run_dir=run_dir, log=lambda line: print(line, flush=True))
    tally = Tally()
    stop = threading.Event()
    procs: list[subprocess.Popen] = []
    fresh_calls = 4

    def run(role: str, calls: int, seed: int, only=None, sent=None) -> subprocess.Popen:
        p = spawn(graph, role, calls, seed, bag, args.call_timeout_s, only, args.default_qos)
        procs.append(p)
        threading.Thread(target=tally.read, args=(p, sent), daemon=True).start()
        return p

    def fresh_loop() -> None:
        seed = 1000
        while not stop.is_set():
            run("fresh", fresh_calls, seed).wait()
            seed += 1

    def victim_loop() -> None:
        seed = 2000
        while not stop.is_set():
            sent = threading.Event()
            p = run("victim", 1, seed, only=["tuner/run_open_loop"], sent=sent)
            if sent.wait(timeout=60):
                time.sleep(0.3 + random.Random(seed).random())
            p.send_signal(signal.SIGKILL)
            p.wait()
            tally.victims += 1
            cancel = run("fresh", 1, seed + 500, only=["tuner/cancel"])
            cancel.wait()
            stop.wait(args.victim_every_s)
            seed += 1

    with graph:
        started = time.monotonic()
        first = run("long", 1, 0, only=["recorder/start"])  # the 5 kHz run records
        first.wait()
        per_long = max(1, (args.calls - 1) // args.long_lived)
        longs = [run("long", per_long, seed) for seed in range(1, args.long_lived + 1)]
        longs += [run("long", args.crowd_calls, 100 + seed, only=["nctf_tuner/get_parameters"])
                  for seed in range(args.crowd)]
        helpers = [threading.Thread(target=fresh_loop, daemon=True),
                   threading.Thread(target=victim_loop, daemon=True)]
        for t in helpers:
            t.start()
        try:
            for p in longs:
                p.wait()
        finally:
            stop.set()
            for t in helpers:
                t.join(timeout=args.call_timeout_s + 30)
            for p in procs:
                if p.poll() is None:
                    p.send_signal(signal.SIGKILL)
                    p.wait()
        elapsed = time.monotonic() - started
    with tally.lock:
        calls = list(tally.calls)
    answered = [c for c in calls if c["answered"]]
    lost = [c for c in calls if not c["answered"]]
    by_role = {r: sum(c["role"] == r for c in calls) for r in ("long", "fresh")}
    print(f"{len(calls)} calls in {elapsed:.0f} s: {by_role['long']} from long-lived "
          f"clients ({args.crowd} x {args.crowd_calls} of them the crowd's), "
          f"{by_role['fresh']} from fresh processes; {tally.victims} clients "
          "killed mid-call (tuner/run_open_loop), each followed by tuner/cancel")
    for c in lost:
        print(f"  lost: {c['name']} ({c['role']}, {'fresh' if c['fresh'] else 'kept'} "
              f"client, service {'seen' if c['service_seen'] else 'never seen'})")
    print(f"logs in {run_dir}")
    max_latency = max((c["latency_s"] for c in answered), default=0.0)
    print(f"stress_services: {len(calls)} calls, {len(answered)} answered, "
          f"{len(lost)} lost, max latency {max_latency:.2f} s")
    return 0 if not lost and calls else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd")
    w = sub.add_parser("_worker")  # one client process (internal)
    w.add_argument("--role", choices=("long", "fresh", "victim"), required=True)
    w.add_argument("--calls", type=int, required=True)
    w.add_argument("--seed", type=int, required=True)
    w.add_argument("--bag", required=True)
    w.add_argument("--call-timeout-s", type=float, required=True)
    w.add_argument("--only", nargs="*")
    w.add_argument("--default-qos", action="store_true")
    ap.add_argument("--calls", type=int, default=2000,
                    help="calls from the long-lived clients (fresh ones add theirs)")
    ap.add_argument("--long-lived", type=int, default=3, help="long-lived client processes")
    ap.add_argument("--crowd", type=int, default=4,
                    help="processes calling one quick service at once (0: none)")
    ap.add_argument("--crowd-calls", type=int, default=300, help="calls of each of them")
    ap.add_argument("--victim-every-s", type=float, default=5.0,
                    help="a client killed mid-call this often")
    ap.add_argument("--call-timeout-s", type=float, default=30.0,
                    help="a call not answered this soon is lost")
    ap.add_argument("--default-qos", action="store_true",
                    help="clients with rclpy's default service QoS (10 deep)")
    ap.add_argument("--domain", type=int, default=225, help="ROS_DOMAIN_ID of the graph")
    ap.add_argument("--discovery", choices=DISCOVERY_MODES, default=None,
                    help="scripts/env.sh's NCTF_DISCOVERY (default: this shell's)")
    ap.add_argument("--run-dir", type=Path, default=None, help="logs (default: a temp dir)")
    args = ap.parse_args(argv)
    return worker(args) if args.cmd == "_worker" else supervise(args)


if __name__ == "__main__":
    sys.exit(main())
