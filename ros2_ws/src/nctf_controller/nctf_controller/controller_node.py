"""ROS 2 node of the NCTF controller: the ControllerCore once per stage sample.

Subscribes stage/state and reference; publishes stage/current_command (one per sample,
carrying the sample index it answers) and controller/state. Modes idle, open_loop,
p_nctf, nctf, pid, set by service; gains are parameters changeable live (validated);
the NCT is loaded by service. Runs armed by the tuner (controller/start_run) are
stepped through nctf_controller.runs.Run and fetched with controller/get_run.
"""

from __future__ import annotations

import math
import os
import threading

import numpy as np
import rclpy
from nctf_msgs.msg import ControllerState, CurrentCommand, PositionReference, StageState
from nctf_msgs.srv import GetRun, LoadNct, SetControllerMode, StartRun
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from .control_law import IDLE, MODES, NCTF, OPEN_LOOP, P_NCTF, PID, ControllerCore
from .nct import Nct
from .runs import Run, RunSpec
from .stage import ControlSetup

NODE_NAME = "nctf_controller"
STREAM_QOS = QoSProfile(depth=25000, reliability=ReliabilityPolicy.RELIABLE)
"""Reliable, 5 s deep at 5 kHz: a recorder lagging by up to 5 s loses nothing."""
SAMPLE_PERIOD_S = 2e-4
MAX_TRACES = 8  # finished run traces kept for get_run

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
}


class ControllerNode(Node):
    """Wiring only: the per-sample work is ControllerCore.step and Run.record."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        for name, (default, desc, rng) in PARAMS.items():
            d = ParameterDescriptor(description=desc)
            if rng is not None:
                d.floating_point_range = [rng]
            self.declare_parameter(name, default, d)
        self.cfg = {n: self.get_parameter(n).value for n in PARAMS}
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self.core = ControllerCore(SAMPLE_PERIOD_S, float(self.cfg["u_max_a"]))
        self.nct: Nct | None = None
        self.setup = ControlSetup(IDLE)
        self.reference_m: float | None = None
        self.last_k = -1
        self.last_cmd = 0.0
        self.armed: tuple[RunSpec, int] | None = None
        self.run: Run | None = None
        self.traces: dict[str, Run] = {}
        self._restore: ControlSetup | None = None
        self._lock = threading.Lock()

        self.pub_cmd = self.create_publisher(CurrentCommand, "stage/current_command", STREAM_QOS)
        self.pub_state = self.create_publisher(ControllerState, "controller/state", STREAM_QOS)
        self.create_subscription(StageState, "stage/state", self._on_state, STREAM_QOS)
        self.create_subscription(PositionReference, "reference", self._on_reference, 10)
        self.create_service(SetControllerMode, "controller/set_mode", self._on_set_mode)
        self.create_service(LoadNct, "controller/load_nct", self._on_load_nct)
        self.create_service(StartRun, "controller/start_run", self._on_start_run)
        self.create_service(GetRun, "controller/get_run", self._on_get_run)
        self.get_logger().info("nctf_controller up: mode idle, no NCT loaded")

    # -- per sample -----------------------------------------------------------------
    def _on_state(self, msg: StageState) -> None:
        k = int(msg.sample_index)
        with self._lock:
            if k == self.last_k:  # the stage resent a sample: answer again, do not step
                self._publish_command(msg, self.last_cmd)
                return
            x = msg.position_m
            if self.armed is not None and (self.armed[1] < 0 or k >= self.armed[1]):
                self._start_run(x, k)
            elif k != self.last_k + 1:
                self.core.reset(x)  # first sample seen, or the stage restarted
                if self.run is not None:
                    self._finish_run(f"stage sample gap ({self.last_k} -> {k}): "
                                     "stage reset or restarted mid-run")
            run = self.run
            ref = run.reference() if run is not None else self._hold_reference(x)
            try:
                u = self.core.step(x, ref)
            except ValueError as exc:
                self.get_logger().error(f"sample {k}: {exc}; commanding 0 A",
                                        throttle_duration_sec=1.0)
                u = 0.0
            self.last_k, self.last_cmd = k, u
            self._publish_command(msg, u)
            if run is not None:
                run.record(x, ref, u, msg.current_a, msg.amplifier_saturated,
                           self.core.state().frozen, msg.fault)
                if run.done:
                    self._finish_run("")
            if k % int(self.cfg["state_every"]) == 0:
                self._publish_state(msg, ref, u)

    def _hold_reference(self, x: float) -> float:
        if self.reference_m is None:
            self.reference_m = x  # a closed loop entered without a reference holds here
        return self.reference_m

    def _publish_command(self, state: StageState, u: float) -> None:
        cmd = CurrentCommand()
        cmd.header.stamp = state.header.stamp
        cmd.sample_index = state.sample_index
        cmd.current_a = u
        self.pub_cmd.publish(cmd)

    def _publish_state(self, st: StageState, ref: float, u: float) -> None:
        c = self.core.state()
        m = ControllerState()
        m.header.stamp = st.header.stamp
        m.sample_index = st.sample_index
        m.mode = c.mode
        m.reference_m = ref
        m.position_m = st.position_m
        m.error_m, m.error_rate_m_s, m.nct_rate_m_s = c.e, c.e_rate, c.nct_rate
        m.up_m_s, m.uo_a, m.ui_a, m.u_a = c.up, c.uo, c.ui, c.uo + c.ui
        m.command_a = u
        m.integrator_frozen = c.frozen
        opts = (self.run.spec.setup if self.run is not None else self.setup).options
        m.kp_a_s_per_m = float(opts.get("kp", 0.0))
        m.ki_a_per_m = float(opts.get("ki", 0.0))
        self.pub_state.publish(m)

    # -- runs -------------------------------------------------------------------------
    def _start_run(self, x: float, k: int) -> None:
        spec, _ = self.armed
        self.armed = None
        self._restore = self.setup
        self.core.configure(**spec.setup.kwargs())
        self.core.reset(x)
        self.run = Run(spec, k)

    def _finish_run(self, fault: str) -> None:
        run = self.run
        if fault:
            run.fault = fault
            self.get_logger().error(f"run {run.spec.run_id}: {fault}")
        self.traces[run.spec.run_id] = run
        while len(self.traces) > MAX_TRACES:
            self.traces.pop(next(iter(self.traces)))
        self.run = None
        self.reference_m = run.spec.reference_m[-1]
        self._apply(self._restore or ControlSetup(IDLE))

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
                           [float(r) for r in req.reference_m], int(req.n_samples)).validate()
            ControllerCore(SAMPLE_PERIOD_S, self.core.u_max).configure(**spec.setup.kwargs())
        except ValueError as exc:
            res.success, res.message = False, f"run refused: {exc}"
            return res
        with self._lock:
            if self.run is not None or self.armed is not None:
                res.success, res.message = False, "run refused: another run is armed or going"
                return res
            self.armed = (spec, int(req.start_index))
        res.success, res.message = True, f"run {req.run_id} armed ({spec.n_samples} samples)"
        return res

    def _on_get_run(self, req: GetRun.Request, res: GetRun.Response):
        with self._lock:
            run = self.traces.get(req.run_id)
            going = (self.run is not None and self.run.spec.run_id == req.run_id) or (
                self.armed is not None and self.armed[0].run_id == req.run_id)
        if run is None:
            res.success = going
            res.message = "running" if going else f"no run {req.run_id!r}"
            return res
        rec = run.to_record(SAMPLE_PERIOD_S)
        res.success, res.done, res.fault = True, True, rec.fault
        res.message = f"run {req.run_id}: {rec.t_s.size} samples"
        res.start_index = run.start_index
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
            if self.run is not None or self.armed is not None:
                res.success, res.mode = False, self.setup.mode
                res.message = "mode change refused: a tuner run is armed or going"
                return res
            saved = dict(self.cfg)
            for r in self.set_parameters(gains):
                if not r.successful:
                    self.cfg = saved
                    res.success, res.message, res.mode = False, r.reason, self.setup.mode
                    return res
            try:
                self._apply(self._setup_for(req.mode, req.current_a))
                self.reference_m = None  # hold the position measured at the next sample
                self.last_k = -1  # and restart the velocity estimate there
            except ValueError as exc:
                self.cfg = saved
                res.success, res.message = False, f"mode {req.mode!r} refused: {exc}"
                res.mode = self.setup.mode
                return res
        res.success, res.mode = True, req.mode
        res.message = f"mode {req.mode}"
        self.get_logger().info(res.message)
        return res

    def _on_load_nct(self, req: LoadNct.Request, res: LoadNct.Response):
        try:
            if len(req.error_m) == 0:
                raise ValueError("give the NCT points (loading from file is not supported)")
            e = np.r_[0.0, np.asarray(req.error_m, float)]
            r = np.r_[0.0, np.asarray(req.error_rate_m_s, float)]
            nct = Nct(e, r, float(req.alpha_per_s))
        except (ValueError, TypeError) as exc:
            res.success, res.message = False, f"NCT refused: {exc}"
            return res
        with self._lock:
            self.nct = nct
            if self.setup.mode in (P_NCTF, NCTF):
                self._apply(self._setup_for(self.setup.mode))
        res.success, res.n_points = True, len(req.error_m)
        res.message = f"NCT loaded: {res.n_points} points, alpha {nct.alpha:.1f} 1/s"
        return res

    def _on_reference(self, msg: PositionReference) -> None:
        if not math.isfinite(msg.position_m):
            self.get_logger().error(f"refused non-finite reference {msg.position_m!r} m")
            return
        with self._lock:
            self.reference_m = msg.position_m

    def _on_set_parameters(self, params) -> SetParametersResult:
        new = dict(self.cfg)
        for p in params:
            if p.name not in PARAMS:
                return SetParametersResult(successful=False, reason=f"unknown {p.name}")
            new[p.name] = p.value
        if not int(new["state_every"]) >= 1:
            return SetParametersResult(successful=False, reason="state_every must be >= 1")
        old, self.cfg = self.cfg, new
        try:
            if hasattr(self, "setup"):
                trial = ControllerCore(SAMPLE_PERIOD_S, float(new["u_max_a"]))
                for mode in (self.setup.mode, NCTF if self.nct else IDLE, PID):
                    trial.configure(**self._setup_for(mode).kwargs())
        except ValueError as exc:
            self.cfg = old
            return SetParametersResult(successful=False, reason=str(exc))
        if hasattr(self, "setup") and self.run is None:
            # Live change: the present mode restarts with the new gains (integral zeroed).
            self.core = ControllerCore(SAMPLE_PERIOD_S, float(new["u_max_a"]))
            self._apply(self._setup_for(self.setup.mode))
            self.last_k = -1  # the next sample re-initialises the velocity estimate
        return SetParametersResult(successful=True)


def main(args=None) -> int:
    """Spin on rclpy's EventsExecutor (C++; several times less overhead per callback than
    the SingleThreadedExecutor, which decides the lockstep rate); NCTF_EXECUTOR=single
    selects the classic one."""
    rclpy.init(args=args)
    node = None
    executor = (SingleThreadedExecutor() if os.environ.get("NCTF_EXECUTOR") == "single"
                else EventsExecutor())
    try:
        node = ControllerNode()
        executor.add_node(node)
        while rclpy.ok():  # spin_once in a loop: EventsExecutor.spin() misses SIGINT
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # SIGINT / SIGTERM: a normal way to stop
    finally:
        executor.shutdown()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
