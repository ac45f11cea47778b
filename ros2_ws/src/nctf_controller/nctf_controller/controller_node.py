"""ROS 2 node of the NCTF controller: the ControllerCore once per stage sample.

Subscribes stage/state and reference; publishes stage/current_command (one per sample,
carrying the sample index it answers) and controller/state. Modes idle, open_loop,
p_nctf, nctf, pid, set by service; gains are parameters changeable live (validated);
the NCT is loaded by service. Runs armed by the tuner (controller/start_run) are
stepped through nctf_controller.runs.Run and fetched with controller/get_run.

Per sample the state is taken as raw CDR and the command and controller/state are packed
straight into CDR (nctf_common.cdr, shared with the simulator).
A stage sample index that goes back (the simulator restarted) or a new reset_count (a
stage reset) ends a run with a fault that says so; an index that jumps without a reset is
samples this controller missed (realtime), held in the run's trace and counted.
"""

from __future__ import annotations

import math
import os
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
import yaml
from nctf_common import cdr, intra_process
from nctf_common.node_main import run_node
from nctf_common.qos import (
    STREAM_DEPTH,
    TIME_MODES,
    control_loop_qos,
    service_qos,
    stream_depth_default,
    stream_qos,
)
from nctf_common.timing import SAMPLE_PERIOD_S
from nctf_msgs.msg import ControllerState, CurrentCommand, PositionReference, StageState
from nctf_msgs.srv import GetRun, LoadNct, SetControllerMode, StartRun
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from .control_law import IDLE, MODES, NCTF, OPEN_LOOP, P_NCTF, PID, ControllerCore
from .nct import Nct
from .runs import RunBook, RunSpec
from .stage import ControlSetup

NODE_NAME = "nctf_controller"
NO_STAGE_WARN_S = 10.0
"""Wall time after start-up at which a controller that has heard no stage sample says so."""

_GAIN = FloatingPointRange(from_value=0.0, to_value=1e9, step=0.0)
PARAMS: dict[str, tuple[object, str, FloatingPointRange | None]] = {
    "kp_a_s_per_m": (0.0, "NCTF proportional gain KP (A s/m); 1 A s/mm = 1000", _GAIN),
    "ki_a_per_m": (0.0, "NCTF integral gain KI (A/m)", _GAIN),
    "antiwindup": (True, "conditionally-freeze antiwindup, Eq. 6", None),
    "u_max_a": (6.0, "amplifier limit us of Eq. 6 (A)",
                FloatingPointRange(from_value=0.01, to_value=6.0, step=0.0)),
    "pid.p": (0.0, "PID baseline proportional gain (A/m)", _GAIN),
    "pid.i": (0.0, "PID baseline integral gain (A/(m s))", _GAIN),
    "pid.d": (0.0, "PID baseline derivative gain (A s/m)", _GAIN),
    "pid.i_clamp_max": (6.0, "PID integral term upper clamp (A)", None),
    "pid.i_clamp_min": (-6.0, "PID integral term lower clamp (A)", None),
    "pid.antiwindup_strategy": ("none", "none, back_calculation, conditional_integration",
                                None),
    "pid.tracking_time_constant": (0.0, "back-calculation tracking time (s); 0: auto", None),
    "state_every": (1, "publish controller/state every N samples", None),
    "time_mode": ("lockstep", "the simulator's time mode, lockstep or realtime: the "
                  "stage/state QoS (reliable, best effort); start-up only", None),
    "stream_depth": (STREAM_DEPTH, "history of stage/current_command and controller/state "
                     "(samples): how far a reliable reader outside the process may lag "
                     "without loss (default 5000; 100 in the composed stage); start-up only",
                     None),
}
READ_ONLY = ("time_mode", "stream_depth")


def _fields(msg) -> tuple:
    """A message's field values, arrays as tuples: equal for equal requests (its CDR
    bytes are not: the padding is not cleared)."""
    return tuple((n, tuple(v) if not isinstance(v, (str, bytes, int, float, bool)) else v)
                 for n in msg.get_fields_and_field_types() for v in [getattr(msg, n)])


def nct_from_file(path: str) -> Nct:
    """An NCT saved as YAML: {e_knots, rate_knots, alpha} at the top or under "nct" (what
    the tuner's run_open_loop result file holds); ValueError naming what is wrong."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read an NCT from {path!r}: {exc}") from exc
    if isinstance(data, dict) and isinstance(data.get("nct"), dict):
        data = data["nct"]
    if not isinstance(data, dict):
        raise ValueError(f"{path!r} holds no NCT mapping (e_knots, rate_knots, alpha)")
    try:
        return Nct.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path!r}: {exc}") from exc


class ControllerNode(Node):
    """Wiring only: the per-sample work is ControllerCore.step and Run.record."""

    def __init__(self, time_mode: str | None = None) -> None:
        """time_mode: the stage's, when the composing process knows it (it overrides
        the parameter, which is read-only)."""
        overrides = [] if time_mode is None else [rclpy.Parameter("time_mode", value=time_mode)]
        super().__init__(NODE_NAME, parameter_overrides=overrides)
        for name, (default, desc, rng) in PARAMS.items():
            if name == "stream_depth":
                default = stream_depth_default()  # shallow in the composed stage
            d = ParameterDescriptor(description=desc, read_only=name in READ_ONLY)
            if rng is not None:
                d.floating_point_range = [rng]
            self.declare_parameter(name, default, d)
        self.cfg = {n: self.get_parameter(n).value for n in PARAMS}
        time_mode = self.cfg["time_mode"]
        if time_mode not in TIME_MODES:
            raise ValueError(f"time_mode {time_mode!r}: expected {' or '.join(TIME_MODES)}")
        self.missed_samples = 0  # realtime: stage samples never received, since start-up
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.core = ControllerCore(SAMPLE_PERIOD_S, float(self.cfg["u_max_a"]))
        self.nct: Nct | None = None
        self.setup = ControlSetup.idle()
        self.reference_m: float | None = None
        self.last_k = -1
        self.last_cmd = 0.0
        self.last_resets = -1  # StageState.reset_count of sample last_k
        self._stage_seen = False  # for the one "first stage sample" log line
        self.last_sample_wall = time.monotonic()
        self._armed_wall = self.last_sample_wall
        self._state_every = int(self.cfg["state_every"])
        self.runs = RunBook()
        self._restore: ControlSetup | None = None
        self._lock = threading.Lock()

        stream = stream_qos(self.cfg["stream_depth"])
        self.pub_cmd = intra_process.publisher(self, CurrentCommand, "stage/current_command",
                                               stream)
        self.pub_state = intra_process.publisher(self, ControllerState, "controller/state",
                                                 stream)
        self._state_sub = intra_process.subscription(
            self, StageState, "stage/state", self._on_state,
            control_loop_qos(self.cfg["time_mode"]))
        self.create_subscription(PositionReference, "reference", self._on_reference, 10)
        self.create_service(SetControllerMode, "controller/set_mode", self._on_set_mode,
                            qos_profile=service_qos())
        self.create_service(LoadNct, "controller/load_nct", self._on_load_nct,
                            qos_profile=service_qos())
        self.create_service(StartRun, "controller/start_run", self._on_start_run,
                            qos_profile=service_qos())
        self.create_service(GetRun, "controller/get_run", self._on_get_run,
                            qos_profile=service_qos())
        self._no_stage_timer = self.create_timer(NO_STAGE_WARN_S, self.check_stage_heard)
        self.get_logger().info("nctf_controller up: mode idle, no NCT loaded")

    def check_stage_heard(self) -> list[str]:
        """NO_STAGE_WARN_S after start-up: a warning if no stage sample came, once; what it
        logged (returned for the tests)."""
        if self._no_stage_timer.is_canceled():
            return []
        self._no_stage_timer.cancel()
        if self._stage_seen:
            return []
        msg = (f"no stage/state sample {NO_STAGE_WARN_S:.0f} s after start-up: the "
               "simulator is not running on this ROS_DOMAIN_ID, is held (lockstep, between "
               "runs), or its samples do not reach this node")
        self.get_logger().warn(msg)
        return [msg]

    # -- per sample -----------------------------------------------------------------
    def _on_state(self, data: bytes) -> None:
        sec, nsec, k, x, current, saturated, fault, resets = cdr.read_stage_state(data)
        with self._lock:
            self.last_sample_wall = time.monotonic()
            if not self._stage_seen:
                self._stage_seen = True
                self.get_logger().info(
                    f"first stage sample: {k} (table at {x * 1e3:.3f} mm); answering each")
            if k == self.last_k:  # the stage resent a sample: answer again, do not step
                self.pub_cmd.publish(cdr.current_command(sec, nsec, k, self.last_cmd))
                return
            restarted = 0 <= k < self.last_k  # the simulator's index never goes back
            if restarted and self.runs.armed is not None:
                self._fail_armed(f"simulator restarted (sample index went back from "
                                 f"{self.last_k} to {k}) after the run was armed")
            periods = 1
            reset = self.last_k >= 0 and resets != self.last_resets
            if self.runs.due(k):
                self._start_run(x, k)
            elif self.last_k >= 0 and k > self.last_k + 1 and not reset:
                # samples this controller never got (realtime: it fell behind; the stage
                # held the last command meanwhile); lockstep is reliable: none go missing
                periods = k - self.last_k
                self._missed(periods - 1)
            elif k != self.last_k + 1 or reset:
                if self.last_k >= 0:
                    why = (f"simulator restarted (sample index went back from {self.last_k}"
                           f" to {k})" if restarted else
                           f"stage reset mid-run (sample {self.last_k} -> {k})")
                    if self.runs.run is not None:
                        self._finish_run(why)
                    elif restarted:
                        self.get_logger().warn(f"{why}; controller state reset")
                self.core.reset(x)  # first sample seen, or the stage restarted
            run = self.runs.run
            ref = run.reference() if run is not None else self._hold_reference(x)
            try:
                u = self.core.step(x, ref, periods)
            except ValueError as exc:
                self.get_logger().error(f"sample {k}: {exc}; commanding 0 A",
                                        throttle_duration_sec=1.0)
                u = 0.0
            self.last_k, self.last_cmd, self.last_resets = k, u, resets
            self.pub_cmd.publish(cdr.current_command(sec, nsec, k, u))
            if run is not None:
                run.record(x, ref, u, current, saturated, self.core.state().frozen, fault)
                if run.done:
                    self._finish_run("")
            if k % self._state_every == 0:
                self._publish_state(sec, nsec, k, x, ref, u)

    def _missed(self, n: int) -> None:
        """Count n missed samples; a run in progress holds its last entry over them
        (and ends if they complete it)."""
        self.missed_samples += n
        self.get_logger().warn(f"missed {n} stage sample(s) ({self.missed_samples} since "
                               "start-up): realtime, the controller fell behind",
                               throttle_duration_sec=5.0)
        run = self.runs.run
        if run is not None:
            run.hold(n)
            if run.done:
                self._finish_run("")

    def _hold_reference(self, x: float) -> float:
        if self.reference_m is None:
            self.reference_m = x  # a closed loop entered without a reference holds here
        return self.reference_m

    def _publish_state(self, sec: int, nsec: int, k: int, x: float, ref: float,
                       u: float) -> None:
        c = self.core.state()
        run = self.runs.run
        opts = (run.spec.setup if run is not None else self.setup).options
        self.pub_state.publish(cdr.controller_state(
            sec, nsec, k, c.mode,
            (ref, x, c.e, c.e_rate, c.nct_rate, c.up, c.uo, c.ui, c.uo + c.ui, u),
            c.frozen, float(opts.get("kp", 0.0)), float(opts.get("ki", 0.0))))

    # -- runs -------------------------------------------------------------------------
    def _start_run(self, x: float, k: int) -> None:
        self._restore = self.setup
        run = self.runs.start(k)
        self.core.configure(**run.spec.setup.kwargs())
        self.core.reset(x)

    def _finish_run(self, fault: str) -> None:
        run = self.runs.finish(fault)
        if fault:
            self.get_logger().error(f"run {run.spec.run_id}: {fault}")
        self.reference_m = run.spec.reference_m[-1]
        self._apply(self._restore or ControlSetup.idle())

    def _fail_armed(self, why: str) -> None:
        """End the armed run unstarted: its start index was on the timeline of a
        simulator that is gone, so it must not start on the new one's. Its trace (no
        samples, fault `why`) tells the tuner what happened."""
        run = self.runs.fail_armed(why)
        self.get_logger().error(f"run {run.spec.run_id}: {run.fault}")

    def _abort_run(self) -> str:
        """Idle is the safe stop and is never refused: it ends an armed or going run
        (its trace keeps what it has, with fault "aborted")."""
        if self.runs.run is not None:
            run_id = self.runs.run.spec.run_id
            self._finish_run("aborted: controller set idle")
            return run_id
        return self.runs.disarm()

    def _on_start_run(self, req: StartRun.Request, res: StartRun.Response):
        try:
            nct = self._nct_from(req.nct_error_m, req.nct_rate_m_s, req.nct_alpha_per_s)
            opts = {"kp": req.kp_a_s_per_m, "ki": req.ki_a_per_m, "antiwindup": req.antiwindup,
                    "current_a": req.current_a, "duration_s": req.current_duration_s}
            if req.mode in (P_NCTF, NCTF):
                opts["nct"] = nct
            if req.mode == OPEN_LOOP and req.current_duration_s <= 0.0:
                opts["duration_s"] = math.inf
            spec = RunSpec(req.run_id, ControlSetup(req.mode, opts),
                           [int(i) for i in req.reference_index],
                           [float(r) for r in req.reference_m], int(req.n_samples),
                           _fields(req)).validate()
            ControllerCore(SAMPLE_PERIOD_S, self.core.u_max).configure(**spec.setup.kwargs())
        except ValueError as exc:
            res.success, res.message = False, f"run refused: {exc}"
            return res
        with self._lock:
            was_armed = self.runs.armed
            res.success, res.message = self.runs.arm(spec, int(req.start_index))
            if self.runs.armed is not was_armed:
                self._armed_wall = time.monotonic()
        return res

    def _on_get_run(self, req: GetRun.Request, res: GetRun.Response):
        with self._lock:
            run, going, progress = self.runs.lookup(req.run_id)
            # since the last stage sample, or since the run was armed if that is later
            idle_s = time.monotonic() - max(self.last_sample_wall, self._armed_wall)
        if run is None:
            res.success = going
            res.message = (f"running: {progress} samples, last stage sample {idle_s:.2f} s ago"
                           if going else f"no run {req.run_id!r}")
            res.samples_done = progress
            res.since_last_sample_s = idle_s
            return res
        rec = run.to_record(SAMPLE_PERIOD_S)
        res.success, res.done, res.fault = True, True, rec.fault
        res.samples_done = rec.t_s.size
        res.message = f"run {req.run_id}: {rec.t_s.size} samples" + (
            f", {rec.missed_samples} of them missed (held)" if rec.missed_samples else "")
        res.start_index = run.start_index
        res.missed_samples = rec.missed_samples
        res.time_s, res.position_m = rec.t_s.tolist(), rec.laser_m.tolist()
        res.reference_m, res.command_a = rec.reference_m.tolist(), rec.command_a.tolist()
        res.current_a = rec.current_a.tolist()
        res.saturated, res.frozen = rec.saturated.tolist(), rec.frozen.tolist()
        return res

    # -- modes, NCT, parameters -------------------------------------------------------
    def _nct_from(self, e, rate, alpha) -> Nct | None:
        if len(e) == 0:
            return self.nct
        return Nct(np.asarray(e, float), np.asarray(rate, float), float(alpha))

    def _setup_for(self, mode: str, current_a: float = 0.0) -> ControlSetup:
        c = self.cfg
        opts: dict = {"kp": c["kp_a_s_per_m"], "antiwindup": c["antiwindup"],
                      "current_a": current_a}
        if mode == NCTF:
            opts["ki"] = c["ki_a_per_m"]
        if mode in (P_NCTF, NCTF):
            opts["nct"] = self.nct
        if mode == PID:
            opts["pid_params"] = {
                "p": c["pid.p"], "i": c["pid.i"], "d": c["pid.d"],
                "i_clamp_max": c["pid.i_clamp_max"], "i_clamp_min": c["pid.i_clamp_min"],
                "antiwindup_strategy": c["pid.antiwindup_strategy"],
                "tracking_time_constant": c["pid.tracking_time_constant"],
            }
        return ControlSetup(mode, opts)

    def _apply(self, setup: ControlSetup) -> None:
        self.core.configure(**setup.kwargs())
        self.setup = setup

    def _on_set_mode(self, req: SetControllerMode.Request, res: SetControllerMode.Response):
        if req.mode not in MODES:
            res.success, res.mode = False, self.setup.mode
            res.message = f"unknown mode {req.mode!r}; valid: {', '.join(MODES)}"
            return res
        gains = []
        if req.set_gains:
            gains = [rclpy.Parameter("kp_a_s_per_m", value=float(req.kp_a_s_per_m)),
                     rclpy.Parameter("ki_a_per_m", value=float(req.ki_a_per_m)),
                     rclpy.Parameter("antiwindup", value=bool(req.antiwindup)),
                     rclpy.Parameter("pid.p", value=float(req.pid_kp_a_per_m)),
                     rclpy.Parameter("pid.i", value=float(req.pid_ki_a_per_m_s)),
                     rclpy.Parameter("pid.d", value=float(req.pid_kd_a_s_per_m))]
        with self._lock:
            if self.runs.busy and (req.mode != IDLE or req.set_gains):
                res.success, res.mode = False, self.setup.mode
                res.message = ("mode change refused: a tuner run is armed or going "
                               "(only idle, without gains, may abort it)")
                return res
            aborted = self._abort_run()
            saved = dict(self.cfg)
            r = self.set_parameters_atomically(gains)  # all gains or none
            if not r.successful:
                self.cfg = saved
                res.success, res.message, res.mode = False, r.reason, self.setup.mode
                return res
            try:
                self._apply(self._setup_for(req.mode, req.current_a))
                self.reference_m = None  # hold the position measured at the next sample
                self.last_k = -1  # and restart the velocity estimate there
            except ValueError as exc:
                # a refused mode leaves the gains as they were, parameters included
                self.set_parameters_atomically([rclpy.Parameter(p.name, value=saved[p.name])
                                                for p in gains])
                self.cfg = saved
                res.success, res.message = False, f"mode {req.mode!r} refused: {exc}"
                res.mode = self.setup.mode
                return res
        res.success, res.mode = True, req.mode
        res.message = f"mode {req.mode}" + (f"; run {aborted} aborted" if aborted else "")
        self.get_logger().info(res.message)
        return res

    def _on_load_nct(self, req: LoadNct.Request, res: LoadNct.Response):
        try:
            if len(req.error_m):
                e = np.r_[0.0, np.asarray(req.error_m, float)]
                r = np.r_[0.0, np.asarray(req.error_rate_m_s, float)]
                nct = Nct(e, r, float(req.alpha_per_s))
            elif req.file:
                nct = nct_from_file(req.file)
            else:
                raise ValueError("give the NCT points or a file")
        except (ValueError, TypeError) as exc:
            res.success, res.message = False, f"NCT refused: {exc}"
            return res
        with self._lock:
            self.nct = nct
            if self.setup.mode in (P_NCTF, NCTF):
                self._apply(self._setup_for(self.setup.mode))
        res.success, res.n_points = True, len(nct.e_knots) - 1  # the origin is implied
        res.message = f"NCT loaded: {res.n_points} points, alpha {nct.alpha:.1f} 1/s"
        return res

    def _on_reference(self, msg: PositionReference) -> None:
        if not math.isfinite(msg.position_m):
            self.get_logger().error(f"refused non-finite reference {msg.position_m!r} m")
            return
        with self._lock:
            self.reference_m = msg.position_m

    def _on_set_parameters(self, params) -> SetParametersResult:
        runs = getattr(self, "runs", None)  # None while the constructor declares them
        if runs is not None and runs.busy:
            # the run keeps the set-up it was armed with and restores the one before it,
            # so a change now would be reported as taken and then lost
            return SetParametersResult(successful=False, reason=(
                "a run is armed or going; set parameters after it ends "
                "(controller/get_run says when)"))
        new = dict(self.cfg)
        for p in params:
            if p.name not in PARAMS:
                return SetParametersResult(successful=False, reason=f"unknown {p.name}")
            new[p.name] = p.value
        if not 1 <= int(new["state_every"]) <= 10**9:
            return SetParametersResult(successful=False,
                                       reason="state_every must be in [1, 1e9]")
        for name in ("pid.i_clamp_max", "pid.i_clamp_min", "pid.tracking_time_constant"):
            if not math.isfinite(float(new[name])):
                return SetParametersResult(successful=False, reason=f"{name} must be finite")
        old, self.cfg = self.cfg, new
        self._state_every = int(new["state_every"])
        try:
            if hasattr(self, "setup"):
                trial = ControllerCore(SAMPLE_PERIOD_S, float(new["u_max_a"]))
                for mode in (self.setup.mode, NCTF if self.nct else IDLE, PID):
                    trial.configure(**self._setup_for(mode).kwargs())
        except ValueError as exc:
            self.cfg = old
            self._state_every = int(old["state_every"])
            return SetParametersResult(successful=False, reason=str(exc))
        if hasattr(self, "setup"):
            # Live change: the present mode restarts with the new gains (integral zeroed).
            self.core = ControllerCore(SAMPLE_PERIOD_S, float(new["u_max_a"]))
            self._apply(self._setup_for(self.setup.mode))
            self.last_k = -1  # the next sample re-initialises the velocity estimate
        return SetParametersResult(successful=True)


def main(args=None) -> int:
    """Spin on rclpy's EventsExecutor (C++; several times less overhead per callback than
    the SingleThreadedExecutor, which decides the lockstep rate); NCTF_EXECUTOR=single
    selects the classic one."""
    single = os.environ.get("NCTF_EXECUTOR") == "single"
    return run_node(ControllerNode, SingleThreadedExecutor if single else EventsExecutor,
                    args, spin_once_loop=not single)


if __name__ == "__main__":
    raise SystemExit(main())
