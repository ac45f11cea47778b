"""ROS 2 node of the emulated stage: the plant core at 5 kHz, like a real drive.

Publishes stage/state and stage/truth every sample, /clock (decimated) and
stage/timing; takes stage/current_command; serves stage/reset, release, run_until and
set_friction. The node only wires, without ROS the modules beside it are:
- stage_core: the plant, the sample index, the reset count, the numerical trip;
- drive: which current each sample applies (lockstep: sample k waits for the command
  answering k, resent after `lockstep_resend_s`; realtime: one sample of computation
  delay, zero-order hold, watchdog) and the command statistics;
- stage_services: what the services do (the lockstep hold between the tuner's runs);
- stage_publishers: what is published when (the per-sample messages packed straight
  into CDR bytes; commands are taken as raw CDR too, nctf_common.cdr);
- realtime_loop: the 5 kHz tick loop; node_params: the parameters and their checks.
Physical parameters take effect at the next reset.
"""

from __future__ import annotations

import math
import os
import threading
import time

from nctf_common import cdr, intra_process
from nctf_common.node_main import run_node, start_or_destroy
from nctf_common.parameters import declare_parameters
from nctf_common.qos import (
    control_loop_qos,
    service_qos,
    stream_depth_default,
)
from nctf_common.timing import SAMPLE_PERIOD_S
from nctf_msgs.msg import CurrentCommand
from nctf_msgs.srv import ResetStage, RunUntil, SetFrictionCondition
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from std_srvs.srv import Trigger

from .drive import CommandStats, RealtimeDrive
from .node_params import (
    COUNT_PARAMS,
    NODE_PARAMS,
    READ_ONLY,
    STAGE_PARAMS,
    check_changes,
    check_sample_period,
)
from .realtime_loop import spin_realtime
from .stage_core import STAGE_PARAM_NAMES, StageCore
from .stage_publishers import StagePublishers
from .stage_services import Answer, StageServices

NODE_NAME = "ballscrew_sim"


class SimNode(Node):
    """Wiring only: topics, parameters and services around a BallscrewPlant."""

    sample_period_s = SAMPLE_PERIOD_S
    """The graph's period: `sample_period_s` is read-only and refused unless it is this."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        start_or_destroy(self, self._start)

    def _start(self) -> None:
        values = declare_parameters(self, NODE_PARAMS | STAGE_PARAMS, READ_ONLY,
                                    {"stream_depth": stream_depth_default()})
        check_sample_period(values["sample_period_s"], SAMPLE_PERIOD_S)
        self.cfg = {name: values[name] for name in NODE_PARAMS}
        self.add_on_set_parameters_callback(self._on_set_parameters)
        mode = self.cfg["time_mode"]
        self.lockstep = mode == "lockstep"

        self.stage_publishers = StagePublishers(self, self.cfg["stream_depth"], mode)
        intra_process.subscription(self, CurrentCommand, "stage/current_command",
                                   self._on_command, control_loop_qos(mode))
        for srv_type, name, handler in (
                (ResetStage, "stage/reset", self._on_reset),
                (Trigger, "stage/release", self._on_release),
                (RunUntil, "stage/run_until", self._on_run_until),
                (SetFrictionCondition, "stage/set_friction", self._on_friction)):
            self.create_service(srv_type, name, handler, qos_profile=service_qos())

        self._lock = threading.Lock()
        self.core = StageCore(
            self._stage_values, seed=int(self.cfg["seed"]),
            warm_up_energy_j=float(self.cfg["warm_up_energy_j"]),
            condition=str(self.cfg["friction_condition"]),
            initial_position_m=float(self.cfg["initial_position_m"]))
        self.stage_services = StageServices(self.core, self.lockstep)
        self.hold = self.stage_services.hold
        self.stats = CommandStats()
        self.stats.rate_mark = (time.perf_counter(), 0)
        self.drive = RealtimeDrive(int(self.cfg["watchdog_samples"]))
        self._refresh_counts()
        self.get_logger().info(
            f"ballscrew_sim up: {mode}, friction {self.core.condition}, "
            f"x0 {self.plant.sample().x_m * 1e3:.3f} mm, seed {self.plant.seed}")
        if self.lockstep:
            self.create_timer(0.1, self._lockstep_watch)
            self._publish_sample()

    @property
    def plant(self):
        """The plant in force (the core's)."""
        return self.core.plant

    @property
    def k(self) -> int:
        """The global sample index (the core's)."""
        return self.core.k

    # -- parameters -----------------------------------------------------------------
    def _stage_values(self) -> dict[str, float]:
        return {n: self.get_parameter(n).value for n in STAGE_PARAM_NAMES}

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {p.name: p.value for p in params}
        try:
            check_changes(changes, self._stage_values())
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc) or repr(exc))
        self.cfg.update({k: v for k, v in changes.items() if k in NODE_PARAMS})
        self._refresh_counts()
        self.core.node_parameters_set(changes)
        return SetParametersResult(successful=True)

    def _refresh_counts(self) -> None:
        """The per-sample code reads these instead of converting cfg values each time."""
        pubs = self.stage_publishers
        pubs.publish_truth = bool(self.cfg["publish_truth"])
        (self.drive.watchdog_samples, pubs.clock_every, pubs.stats_every,
         pubs.truth_every) = (int(self.cfg[name]) for name in COUNT_PARAMS)

    def _publish_sample(self) -> None:
        self.stage_publishers.sample(self.core, self.stats)

    # -- commands ---------------------------------------------------------------------
    def _command(self, data: bytes) -> tuple[int, float]:
        k, current = cdr.read_current_command(data)
        if math.isfinite(current):
            return k, current
        self.stats.bad += 1
        self.get_logger().error(
            f"refused non-finite current command {current!r} A for sample {k}; "
            "applying 0 A", throttle_duration_sec=1.0)
        return k, 0.0

    def _on_command(self, data: bytes) -> None:
        k, current = self._command(data)
        lat = time.perf_counter() - self.stage_publishers.sent_wall_s
        if not self.lockstep:
            if self.drive.offer(k, current, self.k):
                self.stats.add_latency(lat)
            else:
                self.stats.late += 1
            return
        with self._lock:
            if not self.hold.takes(k, self.k):
                return  # a duplicate, or an answer to an older sample
            self.stats.add_latency(lat)
            self._advance(current)
            self.hold.stepped(self.k)

    def _lockstep_watch(self) -> None:
        """Lockstep holds while nobody answers (the stage does not move: sim time stops);
        count it, report it on stage/timing, and resend the sample in case it was lost."""
        with self._lock:
            if self.hold.held:
                return
            waited = time.perf_counter() - self.stage_publishers.sent_wall_s
            if waited > float(self.cfg["lockstep_resend_s"]):
                self.stats.missing += 1
                self.get_logger().warn(
                    f"lockstep: no command for sample {self.k} after {waited:.1f} s; "
                    "holding and resending", throttle_duration_sec=5.0)
                self._publish_sample()
                self.stage_publishers.timing_report(self.k, self.stats)

    def realtime_tick(self) -> None:
        """One 5 kHz tick: apply the command answering the last published sample (or hold
        the last one: missing; RealtimeDrive decides), integrate one period, publish the
        next sample."""
        with self._lock:
            tick = self.drive.tick(self.k)
            if tick.stream:
                self.get_logger().info(self.drive.stream_text(tick))
            self.stats.missing += tick.missing
            if tick.tripped:
                self.stats.watchdog += 1
                self.get_logger().error(self.drive.trip_text(self.k))
            self._advance(tick.current_a)

    def _advance(self, current_a: float) -> None:
        """Step the stage one sample and publish it. A plant that fails numerically does
        not kill the node (StageCore.advance): the samples go on with the fault
        `numerical`, so a run under way ends with it instead of waiting for samples;
        stage/release and stage/run_until refuse to start anything new, with the
        reason, until stage/reset recovers."""
        failure = self.core.advance(current_a)
        if failure:
            self.get_logger().error(failure)
        self._publish_sample()

    # -- services (what they do: StageServices) -----------------------------------------
    def _answer(self, answer: Answer, res):
        """Fill a response from a StageServices answer (under the lock) and publish the
        sample the stage waits at if it runs on."""
        if answer.publish:
            self._publish_sample()
        res.success, res.message = answer.success, answer.message
        return res

    def _on_reset(self, req: ResetStage.Request, res: ResetStage.Response):
        with self._lock:
            answer = self.stage_services.reset(req.position_m, req.reset_friction_state,
                                               bool(req.hold))
            self._answer(answer, res)
            res.sample_index = self.k
            res.laser_position_m = self.plant.sample().laser_m
            res.held = self.hold.held
        if res.success:
            self.get_logger().info(res.message + (" (held)" if res.held else ""))
        return res

    def _on_release(self, _req, res: Trigger.Response):
        with self._lock:
            return self._answer(self.stage_services.release(), res)

    def _on_run_until(self, req: RunUntil.Request, res: RunUntil.Response):
        with self._lock:
            res.sample_index = self.k
            return self._answer(self.stage_services.run_until(int(req.until_index)), res)

    def _on_friction(self, req: SetFrictionCondition.Request, res):
        values = (req.tfmax_n_m, req.csd_n_m_s_per_rad) if req.override_values else None
        with self._lock:
            answer, params = self.stage_services.set_friction(req.condition, values)
            self._answer(answer, res)
        if params is not None:
            res.condition = req.condition
            res.tfmax_n_m = params.friction.coulomb_nm
            res.csd_n_m_s_per_rad = params.viscous_nms_per_rad
        return res


def spin_stage(executor, nodes: list, stop: threading.Event) -> None:
    """run_first for run_nodes: the realtime tick loop of the SimNode among `nodes`."""
    sim = next(n for n in nodes if isinstance(n, SimNode))
    spin_realtime(executor, sim, stop)


def main(args=None) -> int:
    """Spin on rclpy's EventsExecutor (C++; several times less overhead per callback than
    the SingleThreadedExecutor, which decides the lockstep rate); NCTF_EXECUTOR=single
    selects the classic one. Realtime runs its 5 kHz tick loop in the same thread."""
    single = os.environ.get("NCTF_EXECUTOR") == "single"
    return run_node(SimNode, SingleThreadedExecutor if single else EventsExecutor, args,
                    spin_once_loop=not single, run_first=spin_realtime)


if __name__ == "__main__":
    raise SystemExit(main())
