"""`nctf`: the command-line client of the NCTF stage graph, for users without the `ros2`
command line.

    nctf status
    nctf reset --position-mm 5 [--hold] [--reset-friction]
    nctf release
    nctf mode nctf [--kp 2400 --ki 1.2e6 --antiwindup/--no-antiwindup]
    nctf mode open_loop --current-a 1.0
    nctf friction warm | tfmax_0.138 | cold [--tfmax 0.02 --csd 0.001]
    nctf open-loop [--current-a 6 --duration-s 0.2 --record-s 1.5]
    nctf kpu --kp-max 5 [--kp-min 0.5 --step-um 1]
    nctf design [--omega-n-t 0.02 0.1 0.3 --margin 0.6 --load]
    nctf stability [--omega-n-t ...]
    nctf step --height-um 10 | --target-mm 6 [--compensator C]
    nctf staircase [--step-nm 5 --n-steps 6 --dwell-s 0.2]
    nctf warm-up [--amplitude-mm 20 --frequency-hz 0.6 --duration-s 40]
    nctf tune [--stability --steps --resolution]
    nctf cancel                  # stop the running tuner experiment
    nctf record start [--bag DIR] [--topics /stage/state ...] | record stop

Each command calls one service of the graph with a deadline (--timeout), prints
`success` and `message`, then the main results as YAML (curves summarised; --full prints
every value, --json the whole response as JSON). Units are SI except where the option
says otherwise (--position-mm, --height-um, --step-nm: the units the paper uses for
them); fields left out are sent as 0 or empty, which the tuner reads as "its default".
Exit codes: 0 success, 1 the service answered success=false, 2 the graph is not up (the
service is not there), 3 no answer within the deadline, 130 interrupted (Ctrl-C).
Ctrl-C during a tuner experiment cancels it (tuner/cancel: controller idle, table at rest
at 0 A) and says what the tuner answered; a second Ctrl-C leaves without waiting.

The same command is `ros2 run nctf_bringup nctf`, `nctf` on the venv's PATH after
scripts/setup.sh, and `./scripts/nctf_cli.py` (any python3). The domain is --domain-id,
else $ROS_DOMAIN_ID, else the graph's default, so a graph started with `graph up` is
found without options. It re-executes itself in the project's ROS 2 environment
(scripts/env.sh) for that domain.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from nctf_bringup import graph

TUNER_PROGRESS = "/tuner/progress"


# -- environment ---------------------------------------------------------------------
def _reexec_in_ros_env(args: argparse.Namespace) -> None:
    """Run again inside the ROS 2 environment of the chosen install and domain."""
    if os.environ.get("NCTF_GRAPH_ENV") == str(Path(args.install).resolve()) and \
            os.environ.get("ROS_DOMAIN_ID") == str(args.domain_id):
        return
    env = graph.ros_env(Path(args.install).resolve(), args.domain_id,
                        discovery=args.discovery)
    py = graph.env_python()
    os.execve(py, [py, "-m", "nctf_bringup.cli", *sys.argv[1:]], env)


# -- messages to plain data ----------------------------------------------------------
def plain(msg):
    """A ROS message as dicts, lists and scalars (what rosidl_runtime_py would give)."""
    if hasattr(msg, "get_fields_and_field_types"):
        return {f: plain(getattr(msg, f)) for f in msg.get_fields_and_field_types()}
    if isinstance(msg, (list, tuple)) or type(msg).__name__ == "array" or \
            hasattr(msg, "tolist"):
        return [plain(v) for v in (msg.tolist() if hasattr(msg, "tolist") else msg)]
    if isinstance(msg, bytes):
        return list(msg)
    return msg


def summarise(data: dict, full: bool) -> dict:
    """Long arrays become one line: count, first, last, min, max."""
    out = {}
    for k, v in data.items():
        if isinstance(v, list) and not full and len(v) > 8:
            nums = [x for x in v if isinstance(x, (int, float)) and not isinstance(x, bool)]
            if len(nums) == len(v):
                out[k] = (f"{len(v)} values, first {v[0]:.6g}, last {v[-1]:.6g}, "
                          f"min {min(nums):.6g}, max {max(nums):.6g}")
            else:
                trues = sum(bool(x) for x in v)
                out[k] = f"{len(v)} values ({trues} true)"
        else:
            out[k] = v
    return out


def print_response(res, args: argparse.Namespace) -> int:
    data = plain(res)
    report_yaml = data.pop("report_yaml", "") if not args.json else ""
    if args.json:
        print(json.dumps(data, indent=1))
    else:
        import yaml

        for k, v in summarise(data, args.full).items():  # short lists on one line
            flow = None if isinstance(v, list) else False
            print(yaml.safe_dump({k: v}, sort_keys=False, width=100,
                                 default_flow_style=flow).rstrip())
        if report_yaml and args.full:
            print("report:\n" + "\n".join("  " + ln for ln in report_yaml.splitlines()))
    return 0 if data.get("success", True) else 1


# -- the client ------------------------------------------------------------------------
class Client:
    """One participant (nctf_bringup.client.GraphClient: each request sent once, with a
    deadline); clear errors when the graph is not there."""

    def __init__(self, args: argparse.Namespace) -> None:
        from nctf_bringup.client import GraphClient

        self.args = args
        self.gc = GraphClient(args.domain_id, f"_nctf_cli_{os.getpid()}")  # "_": hidden
        self.node = self.gc.node
        self.t0 = time.monotonic()

    def close(self) -> None:
        self.gc.close()

    def spin(self, timeout_s: float) -> None:
        self.gc.executor.spin_once(timeout_sec=timeout_s)

    def not_up(self, what: str) -> SystemExit:
        d = self.args.domain_id
        state = graph.load_state(Path(self.args.run_dir) if self.args.run_dir
                                  else graph.RUN_BASE / f"domain-{d}")
        hint = ("start it with ./scripts/graph.py up" if state is None else
                "a graph was started here; see ./scripts/graph.py status")
        if "/recorder/" in what:
            hint = "the recorder runs with ./scripts/graph.py up --record"
        print(f"error: the graph is not up on ROS_DOMAIN_ID={d}: {what} ({hint})",
              file=sys.stderr)
        return SystemExit(2)

    def call(self, srv_type, name: str, request, timeout_s: float):
        probe = self.node.create_client(srv_type, name)
        try:
            if not probe.wait_for_service(timeout_sec=self.args.wait):
                raise self.not_up(f"no service {name} after {self.args.wait:g} s")
        finally:
            self.node.destroy_client(probe)
        try:
            return self.gc.call(srv_type, name, request, timeout_s)
        except TimeoutError:
            print(f"error: no answer from {name} within {timeout_s:g} s (it may still be "
                  "running; raise --timeout)", file=sys.stderr)
            raise SystemExit(3) from None

    def get_params(self, node_name: str, names: list[str]) -> dict:
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        res = self.call(GetParameters, f"/{node_name}/get_parameters",
                        GetParameters.Request(names=names), 10.0)
        return {n: parameter_value_to_python(v) for n, v in zip(names, res.values, strict=True)}

    def first_messages(self, topics: dict[str, type], listen_s: float, match_s: float
                       ) -> dict:
        """The first message on each topic (best effort QoS: a listener must not slow the
        5 kHz lockstep loop). Each topic gets listen_s from the moment its subscription
        has matched a publisher, which may take up to match_s: a new participant was
        seen to take seconds to match on a loaded machine, and a fixed 3 s from the
        start reported a running graph as silent."""
        from rclpy.qos import QoSProfile, ReliabilityPolicy

        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        got: dict[str, object] = {}
        subs = {name: self.node.create_subscription(
            t, name, lambda m, n=name: got.setdefault(n, m), qos) for name, t in topics.items()}
        start = time.monotonic()
        matched_at: dict[str, float] = {}
        while True:
            now = time.monotonic()
            for name, sub in subs.items():
                if name not in matched_at and sub.get_publisher_count() > 0:
                    matched_at[name] = now
            if all(n in got or (now > matched_at[n] + listen_s if n in matched_at
                                else now > start + match_s) for n in topics):
                break
            self.spin(0.05)
        for sub in subs.values():
            self.node.destroy_subscription(sub)
        return got

    def graph_nodes(self, want: list[str], timeout_s: float) -> set[str]:
        """Names of the wanted nodes seen within timeout_s (discovery takes a moment)."""
        deadline = time.monotonic() + timeout_s
        seen: set[str] = set()
        while True:
            seen = {n.lstrip("/") for n, _ in self.node.get_node_names_and_namespaces()}
            if all(w in seen for w in want) or time.monotonic() > deadline:
                return seen
            self.spin(0.1)


# -- commands ----------------------------------------------------------------------------
def cmd_status(c: Client, args: argparse.Namespace) -> int:
    from nctf_msgs.msg import ControllerState, StageState, TimingStats

    # every node name once (the composed stage's spec names the simulator's node too);
    # the simulator, controller and tuner are waited for, the optional ones are not
    want = list(dict.fromkeys(name for n in graph.NODES for name in n.node_names))
    seen = c.graph_nodes(["ballscrew_sim", "nctf_controller", "nctf_tuner"], args.wait)
    ours = [n for n in want if n in seen]
    out: dict = {"domain_id": args.domain_id,
                 "nodes": {n: ("up" if n in seen else "not seen") for n in want}}
    if not ours:
        print(f"error: the graph is not up on ROS_DOMAIN_ID={args.domain_id}: none of "
              f"{', '.join(want)} seen within {args.wait:g} s "
              "(start it with ./scripts/graph.py up)", file=sys.stderr)
        return 2
    msgs = c.first_messages({"/stage/state": StageState, "/controller/state": ControllerState,
                             "/stage/timing": TimingStats}, args.listen, args.wait)
    st = msgs.get("/stage/state")
    out["stage"] = "no /stage/state message (held, or lockstep waiting for a command?)" \
        if st is None else {
            "position_mm": round(st.position_m * 1e3, 9), "sample_index": st.sample_index,
            "reset_count": st.reset_count,
            "current_a": st.current_a, "amplifier_saturated": st.amplifier_saturated,
            "fault": st.fault or "none"}
    cs = msgs.get("/controller/state")
    out["controller"] = "no /controller/state message" if cs is None else {
        "mode": cs.mode, "reference_mm": round(cs.reference_m * 1e3, 9),
        "error_nm": round(cs.error_m * 1e9, 3), "command_a": cs.command_a,
        "kp_a_s_per_m": cs.kp_a_s_per_m, "ki_a_per_m": cs.ki_a_per_m,
        "integrator_frozen": cs.integrator_frozen}
    tm = msgs.get("/stage/timing")
    out["timing"] = "no /stage/timing message" if tm is None else {
        k: plain(getattr(tm, k)) for k in (
            "time_mode", "samples", "late_commands", "missing_commands", "watchdog_trips",
            "max_command_latency_s", "mean_command_latency_s", "real_time_factor")}
    if args.json:
        print(json.dumps(out, indent=1))
    else:
        import yaml

        print(yaml.safe_dump(out, sort_keys=False, width=100).rstrip())
    return 0 if len(ours) >= 3 else 1


def cmd_reset(c: Client, args) -> int:
    from nctf_msgs.srv import ResetStage

    req = ResetStage.Request(position_m=args.position_mm * 1e-3, hold=args.hold,
                             reset_friction_state=args.reset_friction)
    return print_response(c.call(ResetStage, "/stage/reset", req, args.timeout or 10), args)


def cmd_release(c: Client, args) -> int:
    from std_srvs.srv import Trigger

    return print_response(c.call(Trigger, "/stage/release", Trigger.Request(),
                                 args.timeout or 10), args)


def cmd_mode(c: Client, args) -> int:
    from nctf_msgs.srv import SetControllerMode

    req = SetControllerMode.Request(mode=args.mode, current_a=args.current_a)
    given = {"kp_a_s_per_m": args.kp, "ki_a_per_m": args.ki, "antiwindup": args.antiwindup,
             "pid.p": args.pid_p, "pid.i": args.pid_i, "pid.d": args.pid_d}
    if any(v is not None for v in given.values()):
        # set_gains applies all six at once: the ones not given keep their values.
        now = c.get_params("nctf_controller", list(given))
        vals = {k: (now[k] if v is None else v) for k, v in given.items()}
        req.set_gains = True
        req.kp_a_s_per_m, req.ki_a_per_m = float(vals["kp_a_s_per_m"]), float(vals["ki_a_per_m"])
        req.antiwindup = bool(vals["antiwindup"])
        req.pid_kp_a_per_m, req.pid_ki_a_per_m_s = float(vals["pid.p"]), float(vals["pid.i"])
        req.pid_kd_a_s_per_m = float(vals["pid.d"])
    return print_response(c.call(SetControllerMode, "/controller/set_mode", req,
                                 args.timeout or 10), args)


def cmd_friction(c: Client, args) -> int:
    from nctf_msgs.srv import SetFrictionCondition

    req = SetFrictionCondition.Request(condition=args.condition)
    if args.tfmax is not None or args.csd is not None:
        if args.tfmax is None or args.csd is None:
            print("error: give both --tfmax and --csd to override the values",
                  file=sys.stderr)
            return 1
        req.override_values, req.tfmax_n_m, req.csd_n_m_s_per_rad = True, args.tfmax, args.csd
    return print_response(c.call(SetFrictionCondition, "/stage/set_friction", req,
                                 args.timeout or 10), args)


class ExperimentWatch:
    """The tuner's progress lines for one experiment: printed (unless --quiet), and
    whether it was seen to start and to end, so that Ctrl-C cancels only what this call
    started."""

    def __init__(self, gc, experiment: str, show: bool) -> None:
        from nctf_msgs.msg import Progress

        self.experiment, self.show = experiment, show
        self.started = self.ended = False
        gc.subscribe(Progress, TUNER_PROGRESS, self._on_progress, 10)

    def _on_progress(self, m) -> None:
        if self.show:
            print(f"  [{m.experiment} {m.fraction * 100:3.0f}%] {m.message}",
                  file=sys.stderr, flush=True)
        if m.experiment != self.experiment:
            return
        if m.fraction >= 1.0:
            self.ended = True
        else:  # "started" or a later line: a subscription matched late misses the first
            self.started = True


def _tuner(c: Client, args, srv_name: str, srv_type, req, default_timeout: float) -> int:
    watch = ExperimentWatch(c.gc, srv_name, show=not args.quiet)
    try:
        res = c.call(srv_type, f"/tuner/{srv_name}", req, args.timeout or default_timeout)
    except KeyboardInterrupt:
        return _cancel_on_interrupt(args, srv_name, watch)
    return print_response(res, args)


def _cancel_on_interrupt(args, srv_name: str, watch: ExperimentWatch,
                         listen_s: float = 5.0) -> int:
    """Ctrl-C during a tuner call: cancel the experiment if this call started it (seen
    on tuner/progress, now or within listen_s), from a new participant (SIGINT shut the
    call's one down). Returns 130, the exit status of an interrupted command."""
    from std_srvs.srv import Trigger

    from nctf_bringup.client import GraphClient

    print(f"interrupted: cancelling tuner/{srv_name} (tuner/cancel)", file=sys.stderr,
          flush=True)
    gc = GraphClient(args.domain_id, f"_nctf_cli_{os.getpid()}_cancel")
    try:
        if not (watch.started or watch.ended):
            watch = ExperimentWatch(gc, srv_name, show=False)
            end = time.monotonic() + listen_s
            while not (watch.started or watch.ended) and time.monotonic() < end:
                gc.executor.spin_once(timeout_sec=0.1)
        if watch.ended or not watch.started:
            print(f"interrupted: tuner/{srv_name} was not seen running; nothing cancelled "
                  "(if it runs, stop it with ./scripts/nctf_cli.py cancel)", file=sys.stderr)
            return 130
        res = gc.call(Trigger, "/tuner/cancel", Trigger.Request(), 120.0)
        word = "cancelled" if res.success else "not cancelled"
        print(f"interrupted, {word}: {res.message}", file=sys.stderr)
        return 130
    except TimeoutError as exc:
        print(f"interrupted: tuner/cancel gave no answer ({exc}); tuner/{srv_name} may still "
              "be running", file=sys.stderr)
        return 130
    finally:
        gc.close()


def cmd_cancel(c: Client, args) -> int:
    from std_srvs.srv import Trigger

    return print_response(c.call(Trigger, "/tuner/cancel", Trigger.Request(),
                                 args.timeout or 120), args)


def cmd_open_loop(c: Client, args) -> int:
    from nctf_msgs.srv import RunOpenLoop

    req = RunOpenLoop.Request(current_a=args.current_a, duration_s=args.duration_s,
                              record_s=args.record_s, load_nct=not args.no_load_nct)
    return _tuner(c, args, "run_open_loop", RunOpenLoop, req, 300)


def cmd_kpu(c: Client, args) -> int:
    from nctf_msgs.srv import FindUltimateGain

    req = FindUltimateGain.Request(
        kp_min_a_s_per_mm=args.kp_min, kp_max_a_s_per_mm=args.kp_max,
        step_m=args.step_um * 1e-6, max_iterations=args.max_iterations,
        tolerance_a_s_per_mm=args.tolerance, trial_duration_s=args.trial_duration_s,
        oscillation_threshold_m=args.threshold_nm * 1e-9)
    return _tuner(c, args, "find_ultimate_gain", FindUltimateGain, req, 1800)


def cmd_design(c: Client, args) -> int:
    from nctf_msgs.srv import DesignCompensators

    req = DesignCompensators.Request(
        kpu_a_s_per_mm=args.kpu, omega_n_t=args.omega_n_t, names=args.names,
        margin=args.margin, load=args.load)
    return _tuner(c, args, "design_compensators", DesignCompensators, req, 60)


def cmd_stability(c: Client, args) -> int:
    from nctf_msgs.srv import CheckStabilityLimit

    req = CheckStabilityLimit.Request(omega_n_t=args.omega_n_t, step_m=args.step_um * 1e-6,
                                      trial_duration_s=args.trial_duration_s)
    return _tuner(c, args, "check_stability_limit", CheckStabilityLimit, req, 3600)


def cmd_step(c: Client, args) -> int:
    from nctf_msgs.srv import RunStep

    req = RunStep.Request(duration_s=args.duration_s, antiwindup=not args.no_antiwindup,
                          compensator=args.compensator,
                          settle_band_m=args.settle_band_nm * 1e-9)
    if args.target_mm is not None:
        req.relative, req.target_m = False, args.target_mm * 1e-3
    else:
        req.relative, req.step_m = True, args.height_um * 1e-6
    return _tuner(c, args, "run_step", RunStep, req, 600)


def cmd_staircase(c: Client, args) -> int:
    from nctf_msgs.srv import RunResolutionTest

    req = RunResolutionTest.Request(step_m=args.step_nm * 1e-9, n_steps=args.n_steps,
                                    dwell_s=args.dwell_s, compensator=args.compensator)
    return _tuner(c, args, "run_resolution_test", RunResolutionTest, req, 600)


def cmd_warm_up(c: Client, args) -> int:
    from nctf_msgs.srv import RunWarmUp

    req = RunWarmUp.Request(amplitude_m=args.amplitude_mm * 1e-3,
                            frequency_hz=args.frequency_hz, duration_s=args.duration_s,
                            curve_rate_hz=args.curve_rate_hz)
    return _tuner(c, args, "run_warm_up", RunWarmUp, req, 3600)


def cmd_tune(c: Client, args) -> int:
    from nctf_msgs.srv import RunFullTuning

    req = RunFullTuning.Request(
        check_stability_limit=args.stability,
        run_steps=args.steps, run_resolution_test=args.resolution,
        open_loop_current_a=args.open_loop_current_a,
        open_loop_duration_s=args.open_loop_duration_s,
        ultimate_gain_step_m=args.kpu_step_um * 1e-6, omega_n_t=args.omega_n_t,
        margin=args.margin, step_heights_m=[h * 1e-6 for h in args.step_heights_um],
        output_dir=args.output_dir)
    return _tuner(c, args, "run_full_tuning", RunFullTuning, req, 7200)


def cmd_record(c: Client, args) -> int:
    from nctf_msgs.srv import StartRecording, StopRecording

    if args.action == "start":
        req = StartRecording.Request(bag_path=args.bag, topics=args.topics)
        res = c.call(StartRecording, "/recorder/start", req, args.timeout or 30)
    else:
        res = c.call(StopRecording, "/recorder/stop", StopRecording.Request(),
                     args.timeout or 60)
    return print_response(res, args)


# -- argument parsing ---------------------------------------------------------------------
def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="nctf", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--domain-id", type=int, default=None,
                    help=f"ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID or {graph.DEFAULT_DOMAIN})")
    ap.add_argument("--install", default=str(graph.DEFAULT_INSTALL),
                    help="workspace install folder (default: ros2_ws/install)")
    ap.add_argument("--run-dir", help="the graph's run dir, for hints (default .run/domain-D)")
    ap.add_argument("--discovery", default=None, choices=graph.DISCOVERY_MODES,
                    help="scripts/env.sh's NCTF_DISCOVERY (default: $NCTF_DISCOVERY, else "
                         "loopback)")
    ap.add_argument("--timeout", type=float, default=None,
                    help="deadline for the answer (s); each command has its own default")
    ap.add_argument("--wait", type=float, default=5.0,
                    help="how long to look for the service / nodes (s, default 5)")
    ap.add_argument("--full", action="store_true",
                    help="print every value of the curves (and tune's full report)")
    ap.add_argument("--json", action="store_true", help="print the whole response as JSON")
    ap.add_argument("--quiet", action="store_true", help="no tuner progress lines")
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser("status", help="nodes up, stage position, controller mode, timing")
    s.add_argument("--listen", type=float, default=3.0,
                   help="how long to wait for one message of each topic once it is "
                        "matched (s; matching may take up to --wait)")
    s = sub.add_parser("reset", help="stage/reset: the table at rest at a position")
    s.add_argument("--position-mm", type=float, required=True)
    s.add_argument("--hold", action="store_true", help="lockstep: wait for `release`")
    s.add_argument("--reset-friction", action="store_true",
                   help="also reset the friction state (warmth, bristles)")
    sub.add_parser("release", help="stage/release: start publishing after a held reset")
    s = sub.add_parser("mode", help="controller/set_mode (gains not given are kept)")
    s.add_argument("mode", choices=("idle", "open_loop", "p_nctf", "nctf", "pid"))
    s.add_argument("--current-a", type=float, default=0.0, help="open_loop current (A)")
    s.add_argument("--kp", type=float, help="NCTF KP (A s/m; 1 A s/mm = 1000 A s/m)")
    s.add_argument("--ki", type=float, help="NCTF KI (A/m)")
    s.add_argument("--antiwindup", action=argparse.BooleanOptionalAction, default=None)
    s.add_argument("--pid-p", type=float, help="PID P (A/m)")
    s.add_argument("--pid-i", type=float, help="PID I (A/(m s))")
    s.add_argument("--pid-d", type=float, help="PID D (A s/m)")
    s = sub.add_parser("friction", help="stage/set_friction (cold, warm, tfmax_<N m>)")
    s.add_argument("condition")
    s.add_argument("--tfmax", type=float, help="override Tfmax (N m); needs --csd")
    s.add_argument("--csd", type=float, help="override Csd (N m s/rad); needs --tfmax")

    s = sub.add_parser("open-loop", help="tuner/run_open_loop: NCT, alpha, K")
    s.add_argument("--current-a", type=float, default=0.0, help="ur (A); 0: tuner default")
    s.add_argument("--duration-s", type=float, default=0.0, help="tr (s)")
    s.add_argument("--record-s", type=float, default=0.0, help="record length (s)")
    s.add_argument("--no-load-nct", action="store_true", help="do not load the NCT")
    s = sub.add_parser("kpu", help="tuner/find_ultimate_gain: KPu, zeta_prac")
    s.add_argument("--kp-min", type=float, default=0.0, help="A s/mm; 0: tuner default")
    s.add_argument("--kp-max", type=float, default=5.0, help="A s/mm (default 5)")
    s.add_argument("--step-um", type=float, default=0.0, help="excitation (um); 0: default")
    s.add_argument("--max-iterations", type=int, default=0)
    s.add_argument("--tolerance", type=float, default=0.0, help="A s/mm")
    s.add_argument("--trial-duration-s", type=float, default=0.0)
    s.add_argument("--threshold-nm", type=float, default=0.0, help="oscillation p-p (nm)")
    s = sub.add_parser("design", help="tuner/design_compensators (Eq. 3)")
    s.add_argument("--kpu", type=float, default=0.0, help="A s/mm; 0: the last search's")
    s.add_argument("--omega-n-t", type=float, nargs="*", default=[])
    s.add_argument("--names", nargs="*", default=[])
    s.add_argument("--margin", type=float, default=0.0, help="0..1; 0: default (0.6)")
    s.add_argument("--load", action="store_true", help="load the last one into the controller")
    s = sub.add_parser("stability", help="tuner/check_stability_limit (Fig. 9)")
    s.add_argument("--omega-n-t", type=float, nargs="*", default=[])
    s.add_argument("--step-um", type=float, default=0.0)
    s.add_argument("--trial-duration-s", type=float, default=0.0)
    s = sub.add_parser("step", help="tuner/run_step (Figs. 13-15)")
    g = s.add_mutually_exclusive_group(required=True)
    g.add_argument("--height-um", type=float,
                   help="step from the tuner's start position, 5 mm by default (um)")
    g.add_argument("--target-mm", type=float, help="absolute target (mm)")
    s.add_argument("--duration-s", type=float, default=0.0, help="0: by the step height")
    s.add_argument("--compensator", default="", help='"A", "B", "C"; "": the last designed')
    s.add_argument("--no-antiwindup", action="store_true")
    s.add_argument("--settle-band-nm", type=float, default=0.0, help="0: default (10 nm)")
    s = sub.add_parser("staircase", help="tuner/run_resolution_test (Fig. 16a)")
    s.add_argument("--step-nm", type=float, default=0.0, help="0: default (5 nm)")
    s.add_argument("--n-steps", type=int, default=0)
    s.add_argument("--dwell-s", type=float, default=0.0)
    s.add_argument("--compensator", default="")
    s = sub.add_parser("warm-up", help="tuner/run_warm_up (Sec. 5)")
    s.add_argument("--amplitude-mm", type=float, default=0.0, help="0: default (20 mm)")
    s.add_argument("--frequency-hz", type=float, default=0.0, help="0: default (0.6 Hz)")
    s.add_argument("--duration-s", type=float, default=0.0, help="0: default (40 s)")
    s.add_argument("--curve-rate-hz", type=float, default=0.0, help="0: no curves")
    s = sub.add_parser("tune", help="tuner/run_full_tuning: the whole procedure")
    s.add_argument("--stability", action="store_true", help="run the stability-limit check")
    s.add_argument("--steps", action="store_true", help="run the step tests")
    s.add_argument("--resolution", action="store_true", help="run the resolution test")
    s.add_argument("--open-loop-current-a", type=float, default=0.0)
    s.add_argument("--open-loop-duration-s", type=float, default=0.0)
    s.add_argument("--kpu-step-um", type=float, default=0.0)
    s.add_argument("--omega-n-t", type=float, nargs="*", default=[])
    s.add_argument("--margin", type=float, default=0.0)
    s.add_argument("--step-heights-um", type=float, nargs="*", default=[])
    s.add_argument("--output-dir", default="")
    sub.add_parser("cancel", help="tuner/cancel: stop the running experiment (idle, at rest)")
    s = sub.add_parser("record", help="recorder/start, recorder/stop")
    s.add_argument("action", choices=("start", "stop"))
    s.add_argument("--bag", default="", help="bag folder; '': the recorder's default")
    s.add_argument("--topics", nargs="*", default=[])
    return ap


COMMANDS = {
    "status": cmd_status, "reset": cmd_reset, "release": cmd_release, "mode": cmd_mode,
    "friction": cmd_friction, "open-loop": cmd_open_loop, "kpu": cmd_kpu,
    "design": cmd_design, "stability": cmd_stability, "step": cmd_step,
    "staircase": cmd_staircase, "warm-up": cmd_warm_up, "tune": cmd_tune,
    "record": cmd_record, "cancel": cmd_cancel,
}


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except BrokenPipeError:
        # the reader went away (`nctf status | head -3`): stop quietly, as a shell tool
        # killed by SIGPIPE does; stdout goes to /dev/null so that the interpreter's
        # final flush does not fail too
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


def _main(argv: list[str] | None) -> int:
    args = parser().parse_args(argv)
    if args.domain_id is None:
        args.domain_id = graph.default_domain()
    for name in ("position_mm", "height_um", "target_mm", "kp", "ki"):
        v = getattr(args, name, None)
        if v is not None and not math.isfinite(v):
            print(f"error: --{name.replace('_', '-')} must be finite", file=sys.stderr)
            return 1
    if argv is None:
        _reexec_in_ros_env(args)
    c = Client(args)
    try:
        return COMMANDS[args.command](c, args)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    finally:
        c.close()


if __name__ == "__main__":
    raise SystemExit(main())
