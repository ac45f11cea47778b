"""ROS 2 node of the tuner: the paper's experiments as services, through the graph only.

Every experiment function of nctf_controller.experiments / procedure runs here on a
RosStage (topics and services a real stage offers), in the service's executor thread;
the other callbacks (client responses, other services) run on the remaining threads of a
MultiThreadedExecutor, so a long experiment never blocks the node. The lifecycle around
each experiment (one at a time, tuner/cancel, errors as data, the result saved as YAML
under `results_dir`, logged and marked in the bag) is experiment_session's; what the
experiments leave for the next ones (NCT, KPu, compensators) is tuning_state's. This
node wires them to parameters, services and the recorder and controller clients.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from nctf_common.node_main import run_node
from nctf_common.parameters import declare_parameters
from nctf_common.qos import service_qos
from nctf_common.timing import SAMPLE_PERIOD_S
from nctf_msgs.msg import Progress
from nctf_msgs.srv import (
    CheckStabilityLimit,
    DesignCompensators,
    FindUltimateGain,
    LoadNct,
    RunFullTuning,
    RunOpenLoop,
    RunResolutionTest,
    RunStep,
    RunWarmUp,
    SetControllerMode,
    StartRecording,
    StopRecording,
)
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from . import experiments as ex
from . import tuner_replies as reply
from . import tuner_requests as rq
from .control_law import Mode
from .design import Compensator, design_compensators, zeta_prac
from .experiment_session import ExperimentSession, Ports, stamped
from .nct import Nct
from .procedure import run_procedure
from .ros_stage import RosStage
from .tuning_state import TunerState

NODE_NAME = "nctf_tuner"
T = SAMPLE_PERIOD_S
PARAMS = {
    "results_dir": ("nctf_results", "where every experiment's result is saved as YAML"),
    "record": (False, "start/stop the recorder around each experiment"),
    "bag_dir": ("bags", "folder for the bags the tuner records"),
    "travel_min_m": (0.0, "lower travel limit that targets must respect (m)"),
    "travel_max_m": (55e-3, "upper travel limit that targets must respect (m)"),
    "start_position_m": (5e-3, "where experiments start from rest (m)"),
}


class TunerNode(Node):
    """Services around experiments.py, run by an ExperimentSession on a TunerState."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        declare_parameters(self, PARAMS)
        self._client_group = ReentrantCallbackGroup()
        self.stage = RosStage(self, self._client_group)
        self.pub_progress = self.create_publisher(Progress, "tuner/progress", 10)
        self._set_mode = self._client(SetControllerMode, "controller/set_mode")
        self._load_nct = self._client(LoadNct, "controller/load_nct")
        self._rec_start = self._client(StartRecording, "recorder/start")
        self._rec_stop = self._client(StopRecording, "recorder/stop")
        self.state = TunerState()
        self.session = ExperimentSession(self.stage, Ports(
            record_start=self._record_start, record_stop=self._record_stop,
            set_idle=self._set_idle, progress=self._progress,
            results_dir=lambda: self.get_parameter("results_dir").value), self.get_logger())
        services = self._service_table()
        group = ReentrantCallbackGroup()  # refusals of a second request are answered at once
        for name, (srv, fn) in services.items():
            self.create_service(srv, f"tuner/{name}", self.session.handler(name, fn),
                                callback_group=group, qos_profile=service_qos())
        # its own group: one cancel at a time, and waiting ones hold no executor thread
        self.create_service(Trigger, "tuner/cancel", self._on_cancel,
                            callback_group=MutuallyExclusiveCallbackGroup(),
                            qos_profile=service_qos())
        self.get_logger().info(f"nctf_tuner up: services {', '.join(services)}, cancel")

    def _client(self, srv_type, name: str):
        return self.create_client(srv_type, name, qos_profile=service_qos(),
                                  callback_group=self._client_group)

    def _service_table(self) -> dict[str, tuple[type, Callable]]:
        return {
            "run_open_loop": (RunOpenLoop, self.run_open_loop),
            "find_ultimate_gain": (FindUltimateGain, self.find_ultimate_gain),
            "design_compensators": (DesignCompensators, self.design),
            "check_stability_limit": (CheckStabilityLimit, self.check_stability_limit),
            "run_step": (RunStep, self.run_step),
            "run_resolution_test": (RunResolutionTest, self.run_resolution_test),
            "run_warm_up": (RunWarmUp, self.run_warm_up),
            "run_full_tuning": (RunFullTuning, self.run_full_tuning),
        }

    def _on_cancel(self, _req: Trigger.Request, res: Trigger.Response) -> Trigger.Response:
        """tuner/cancel: stop the running experiment and answer once the tuner is free
        (the experiment's own call is answered "cancelled" first)."""
        res.success, res.message = self.session.cancel()
        return res

    # -- the session's ports: the recorder, the controller's mode, tuner/progress --------
    def _record_start(self, name: str) -> str:
        if not self.get_parameter("record").value:
            return ""
        path = Path(self.get_parameter("bag_dir").value) / stamped(name)
        # a start waits up to the recorder's match_timeout_s (10 s) for the publishers
        res = self.stage.call(self._rec_start, StartRecording.Request(bag_path=str(path)),
                              30.0)
        return res.bag_path

    def _record_stop(self, bag: str) -> str:
        res = self.stage.call(self._rec_stop, StopRecording.Request(bag_path=bag), 30.0)
        return f"bag {res.bag_path}: {res.message_count} messages"

    def _set_idle(self) -> None:
        self.stage.call(self._set_mode, SetControllerMode.Request(mode=Mode.IDLE.value))

    def _progress(self, experiment: str, message: str, fraction: float) -> None:
        m = Progress(experiment=experiment, message=message, fraction=float(fraction))
        m.header.stamp = self.get_clock().now().to_msg()
        self.pub_progress.publish(m)
        self.get_logger().info(f"[{experiment} {fraction * 100:3.0f}%] {message}")

    def _progress_fn(self, experiment: str) -> ex.Progress:
        return lambda msg, frac: self._progress(experiment, msg, frac)

    # -- helpers ----------------------------------------------------------------------
    def _travel(self) -> rq.Travel:
        g = self.get_parameter
        return rq.Travel(float(g("travel_min_m").value), float(g("travel_max_m").value),
                         float(g("start_position_m").value))

    def _load(self, nct: Nct) -> None:
        """controller/load_nct (the origin is implied there)."""
        self.stage.call(self._load_nct, LoadNct.Request(
            error_m=nct.e_knots[1:].tolist(), error_rate_m_s=nct.rate_knots[1:].tolist(),
            alpha_per_s=float(nct.alpha)))

    def _apply_compensator(self, comp: Compensator, nct: Nct) -> None:
        self._load(nct)
        self.stage.call(self._set_mode, SetControllerMode.Request(
            mode=Mode.NCTF.value, set_gains=True, kp_a_s_per_m=comp.kp, ki_a_per_m=comp.ki,
            antiwindup=True))

    # -- experiments ------------------------------------------------------------------
    def run_open_loop(self, req: RunOpenLoop.Request, res: RunOpenLoop.Response) -> dict:
        a = rq.OpenLoopArgs.of(req)
        ol = ex.open_loop_experiment(self.stage, a.current_a, a.duration_s, a.record_s,
                                     start_m=self._travel().start_m)
        self.state.open_loop = ol
        if req.load_nct:
            self._load(ol.nct)
        return reply.open_loop(res, ol, a.current_a, a.duration_s)

    def find_ultimate_gain(self, req, res) -> dict:
        ol = self.state.need_open_loop()
        a = rq.GainSearchArgs.of(req)
        step = a.trial.step_m
        alpha, K = rq.alpha_and_k(req, ol)
        ug = ex.ultimate_gain_search(self.stage, ol.nct, a.kp_min, a.kp_max, step,
                                     self._travel().start_m, a.trial.duration_s,
                                     abs_tol=a.tolerance, min_amplitude_m=a.trial.threshold_m,
                                     progress=self._progress_fn("find_ultimate_gain"),
                                     max_bisections=a.max_iterations)
        self.state.kpu_a_s_per_m = ug.kpu
        return reply.ultimate_gain(res, ug, step, alpha, K, T)

    def design(self, req, res) -> dict:
        a = rq.DesignArgs.of(req, T, self.state.kpu_a_s_per_m)
        ol = self.state.need_open_loop() if a.needs_open_loop else None
        alpha, K = rq.alpha_and_k(req, ol)
        kpu, margin = a.kpu, a.margin
        comps = design_compensators(kpu, alpha, K, T, a.omega_n_t, margin, a.names)
        self.state.compensators = comps
        if req.load:
            self._apply_compensator(comps[-1], ol.nct)
        return reply.design(res, comps, kpu, alpha, K, margin)

    def check_stability_limit(self, req, res) -> dict:
        ol = self.state.need_open_loop()
        kpu = self.state.need_kpu()
        wts = rq.omega_n_ts("omega_n_t", req.omega_n_t) or list(rq.DEFAULTS.fig9_omega_n_T)
        trial = rq.TrialArgs.of(req)
        ztol = rq.finite("zeta_tolerance", req.zeta_tolerance, 0.0, 1e3)
        pts, zps = [], []
        for i, w in enumerate(wts):
            zp = zeta_prac(w / T, kpu, ol.alpha, ol.K)
            zmax = rq.given(req, "zeta_max", 5.0 * zp, 0.0, 1e6)
            self._progress("check_stability_limit", f"omega_n T = {w}", i / len(wts))
            pts.append(ex.stability_limit_search(
                self.stage, ol.nct, ol.K, w, 0.5 * zp, zmax, trial.step_m,
                self._travel().start_m, trial.duration_s, min_amplitude_m=trial.threshold_m,
                abs_tol=ztol))
            zps.append(zp)
        return reply.stability_limit(res, wts, pts, zps)

    def run_step(self, req: RunStep.Request, res: RunStep.Response) -> dict:
        setup = self.state.nctf_setup(req.compensator, req.antiwindup)
        a = rq.StepArgs.of(req, self._travel())
        start, target = a.start_m, a.target_m
        r = ex.step_test(self.stage, setup, target - start, a.duration_s, start, a.band_m)
        return reply.step(res, r, start, target, req.antiwindup)

    def run_resolution_test(self, req, res) -> dict:
        setup = self.state.nctf_setup(req.compensator)
        travel = self._travel()
        a = rq.StaircaseArgs.of(req, travel)
        step = a.step_m
        sc = ex.staircase_test(self.stage, setup, step, a.n_steps, a.dwell_s,
                               start_m=travel.start_m)
        return reply.staircase(res, sc, step)

    def run_warm_up(self, req, res) -> dict:
        setup = self.state.nctf_setup("")
        a = rq.WarmUpArgs.of(req)
        t = self._travel()
        travel = (t.min_m, t.max_m)
        rec = ex.warm_up_run(self.stage, setup, a.amplitude_m, a.frequency_hz, a.duration_s,
                             centre_m=0.5 * sum(travel),
                             progress=self._progress_fn("run_warm_up"), travel_m=travel)
        return reply.warm_up(res, rec, a.curve_rate_hz, T)

    def run_full_tuning(self, req: RunFullTuning.Request, res) -> dict:
        cfg = rq.procedure_config(req, self._travel())
        result = run_procedure(self.stage, cfg, self._progress_fn("run_full_tuning"))
        self.state.adopt(result)
        self._apply_compensator(result.compensators[-1], result.open_loop.nct)
        return reply.full_tuning(res, result)


def main(args=None) -> int:
    """Five threads: one runs the experiment, one a cancel waiting for it to stop, the
    others serve the experiment's client responses and refuse other requests."""
    return run_node(TunerNode, lambda: MultiThreadedExecutor(num_threads=5), args)


if __name__ == "__main__":
    raise SystemExit(main())
