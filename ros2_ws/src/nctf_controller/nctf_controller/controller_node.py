"""ROS 2 node of the NCTF controller: the ControllerCore once per stage sample.

Subscribes stage/state and reference; publishes stage/current_command (one per sample,
carrying the sample index it answers) and controller/state; serves controller/set_mode,
load_nct, start_run and get_run. The node only wires: the per-sample logic and the runs
the tuner arms are nctf_controller.control_loop (ControlLoop, RunBook), the parameters
and the set-up each mode gets from them nctf_controller.controller_params. Per sample
the state is taken as raw CDR and the command and controller/state are packed straight
into CDR (nctf_common.cdr, shared with the simulator).
"""

from __future__ import annotations

import math
import os
import threading
import time

import rclpy
from nctf_common import cdr, intra_process
from nctf_common.node_main import run_node, start_or_destroy
from nctf_common.parameters import declare_parameters
from nctf_common.qos import (
    control_loop_qos,
    service_qos,
    stream_depth_default,
    stream_qos,
)
from nctf_common.timing import SAMPLE_PERIOD_S
from nctf_msgs.msg import ControllerState, CurrentCommand, PositionReference, StageState
from nctf_msgs.srv import GetRun, LoadNct, SetControllerMode, StartRun
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from .control_law import IDLE, MODES, NCTF, P_NCTF, ControllerCore
from .control_loop import ControlLoop
from .controller_params import PARAMS, READ_ONLY, check_params, setup_for
from .controller_requests import fill_run_reply, loaded_nct, run_spec, set_mode_gains
from .nct import Nct
from .runs import RunBook
from .stage import ControlSetup

NODE_NAME = "nctf_controller"
NO_STAGE_WARN_S = 10.0
"""Wall time after start-up at which a controller that has heard no stage sample says so."""


class ControllerNode(Node):
    """Wiring only: the per-sample work is ControlLoop.on_sample."""

    def __init__(self, time_mode: str | None = None) -> None:
        """time_mode: the stage's, when the composing process knows it (it overrides
        the parameter, which is read-only)."""
        overrides = [] if time_mode is None else [rclpy.Parameter("time_mode", value=time_mode)]
        super().__init__(NODE_NAME, parameter_overrides=overrides)
        start_or_destroy(self, self._start)

    def _start(self) -> None:
        self.cfg = declare_parameters(self, PARAMS, READ_ONLY,
                                      {"stream_depth": stream_depth_default()})
        self.loop = ControlLoop(ControllerCore(SAMPLE_PERIOD_S, float(self.cfg["u_max_a"])),
                                self.get_logger())
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.last_sample_wall = time.monotonic()
        self._armed_wall = self.last_sample_wall
        self._state_every = int(self.cfg["state_every"])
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
        for srv_type, name, handler in (
                (SetControllerMode, "controller/set_mode", self._on_set_mode),
                (LoadNct, "controller/load_nct", self._on_load_nct),
                (StartRun, "controller/start_run", self._on_start_run),
                (GetRun, "controller/get_run", self._on_get_run)):
            self.create_service(srv_type, name, handler, qos_profile=service_qos())
        self._no_stage_timer = self.create_timer(NO_STAGE_WARN_S, self.check_stage_heard)
        self.get_logger().info("nctf_controller up: mode idle, no NCT loaded")

    @property
    def runs(self) -> RunBook:
        return self.loop.runs

    @property
    def nct(self) -> Nct | None:
        return self.loop.nct

    @property
    def setup(self) -> ControlSetup:
        return self.loop.setup

    def check_stage_heard(self) -> list[str]:
        """NO_STAGE_WARN_S after start-up: a warning if no stage sample came, once; what it
        logged (returned for the tests)."""
        if self._no_stage_timer.is_canceled():
            return []
        self._no_stage_timer.cancel()
        if self.loop.stage_seen:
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
            u, ref, fresh = self.loop.on_sample(k, x, current, saturated, fault, resets)
            self.pub_cmd.publish(cdr.current_command(sec, nsec, k, u))
            if fresh and k % self._state_every == 0:
                c = self.loop.core.state()
                kp, ki = self.loop.gains()
                self.pub_state.publish(cdr.controller_state(
                    sec, nsec, k, c.mode,
                    (ref, x, c.e, c.e_rate, c.nct_rate, c.up, c.uo, c.ui, c.uo + c.ui, u),
                    c.frozen, kp, ki))

    # -- runs -------------------------------------------------------------------------
    def _on_start_run(self, req: StartRun.Request, res: StartRun.Response):
        try:
            spec = run_spec(req, self.nct, self.loop.core.u_max)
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
        return fill_run_reply(res, req.run_id, run, going, progress, idle_s)

    # -- modes, NCT, parameters -------------------------------------------------------
    def _on_set_mode(self, req: SetControllerMode.Request, res: SetControllerMode.Response):
        if req.mode not in MODES:
            res.success, res.mode = False, str(self.setup.mode)
            res.message = f"unknown mode {req.mode!r}; valid: {', '.join(MODES)}"
            return res
        gains = [rclpy.Parameter(n, value=v) for n, v in set_mode_gains(req).items()]
        with self._lock:
            if self.runs.busy and (req.mode != IDLE or req.set_gains):
                res.success, res.mode = False, str(self.setup.mode)
                res.message = ("mode change refused: a tuner run is armed or going "
                               "(only idle, without gains, may abort it)")
                return res
            aborted = self.loop.abort_run()
            saved = dict(self.cfg)
            r = self.set_parameters_atomically(gains)  # all gains or none
            if not r.successful:
                self.cfg = saved
                res.success, res.message, res.mode = False, r.reason, str(self.setup.mode)
                return res
            try:
                self.loop.apply(setup_for(req.mode, self.cfg, self.nct, req.current_a))
                self.loop.restart_here()
            except ValueError as exc:
                # a refused mode leaves the gains as they were, parameters included
                self.set_parameters_atomically([rclpy.Parameter(p.name, value=saved[p.name])
                                                for p in gains])
                self.cfg = saved
                res.success, res.message = False, f"mode {req.mode!r} refused: {exc}"
                res.mode = str(self.setup.mode)
                return res
        res.success, res.mode = True, req.mode
        res.message = f"mode {req.mode}" + (f"; run {aborted} aborted" if aborted else "")
        self.get_logger().info(res.message)
        return res

    def _on_load_nct(self, req: LoadNct.Request, res: LoadNct.Response):
        try:
            nct = loaded_nct(req)
        except (ValueError, TypeError) as exc:
            res.success, res.message = False, f"NCT refused: {exc}"
            return res
        with self._lock:
            self.loop.nct = nct
            if self.setup.mode in (P_NCTF, NCTF):
                self.loop.apply(setup_for(self.setup.mode, self.cfg, nct))
        res.success, res.n_points = True, len(nct.e_knots) - 1  # the origin is implied
        res.message = f"NCT loaded: {res.n_points} points, alpha {nct.alpha:.1f} 1/s"
        return res

    def _on_reference(self, msg: PositionReference) -> None:
        if not math.isfinite(msg.position_m):
            self.get_logger().error(f"refused non-finite reference {msg.position_m!r} m")
            return
        with self._lock:
            self.loop.reference_m = msg.position_m

    def _on_set_parameters(self, params) -> SetParametersResult:
        loop = self.loop
        if loop.runs.busy:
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
        try:
            check_params(new, self.setup.mode, self.nct)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.cfg = new
        self._state_every = int(new["state_every"])
        # Live change: the present mode restarts with the new gains (integral zeroed).
        loop.core = ControllerCore(SAMPLE_PERIOD_S, float(new["u_max_a"]))
        loop.apply(setup_for(self.setup.mode, new, self.nct))
        loop.last_k = -1  # the next sample re-initialises the velocity estimate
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
