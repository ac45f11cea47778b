"""ROS 2 node of the emulated stage: the plant core at 5 kHz, like a real drive.

Publishes stage/state and stage/truth every sample, /clock (decimated) and
stage/timing; takes stage/current_command. Two time modes:
- lockstep: sample k is published, the command answering k is awaited, then one period
  is integrated. Event-driven (each command callback steps once), deterministic.
- realtime: a 5 kHz wall-clock loop holds the last command (zero-order hold), counts
  late and missing commands, and a watchdog drops the current to 0 after
  `watchdog_samples` samples without a fresh command.
Sample index and sim time never go backwards: a reset moves the table, not the clock.
Physical parameters (Table 1, friction, sensors) take effect at the next reset.
"""

from __future__ import annotations

import math
import os
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from nctf_msgs.msg import CurrentCommand, StageState, StageTruth, TimingStats
from nctf_msgs.srv import ResetStage, SetFrictionCondition
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from .params import StageParams, flat_params, friction_condition, from_flat
from .plant import BallscrewPlant

NODE_NAME = "ballscrew_sim"
STREAM_QOS = QoSProfile(depth=25000, reliability=ReliabilityPolicy.RELIABLE)
"""Reliable, 5 s deep at 5 kHz: a recorder lagging by up to 5 s loses nothing."""

NODE_PARAMS: dict[str, tuple[object, str]] = {
    "time_mode": ("lockstep", "lockstep (deterministic) or realtime (5 kHz wall clock)"),
    "seed": (0, "laser noise seed; the same seed gives the same run"),
    "initial_position_m": (10e-3, "table position at start-up and default reset (m)"),
    "friction_condition": ("cold", "cold, warm or tfmax_<N m> (Section 6)"),
    "warm_up_energy_j": (300.0, "friction energy that warms the stage by 1-1/e (J); 0 off"),
    "watchdog_samples": (50, "realtime: samples without a command before current -> 0"),
    "clock_every": (5, "publish /clock every N samples (5: 1 kHz)"),
    "publish_truth": (True, "publish stage/truth (ground truth for analysis) every sample"),
    "stats_every": (500, "publish stage/timing every N samples"),
    "lockstep_resend_s": (0.5, "lockstep: republish the waiting sample after this wall time"),
}


def _stamp(t_s: float) -> Time:
    sec = math.floor(t_s)
    return Time(sec=int(sec), nanosec=int(round((t_s - sec) * 1e9)) % 1_000_000_000)


class SimNode(Node):
    """Wiring only: topics, parameters and services around a BallscrewPlant."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        for name, (default, desc) in NODE_PARAMS.items():
            self.declare_parameter(name, default, ParameterDescriptor(description=desc))
        for name, value in flat_params(StageParams()).items():
            self.declare_parameter(name, value, ParameterDescriptor(
                description="stage parameter, SI (see ballscrew_sim/params.py); next reset"))
        self.cfg = {name: self.get_parameter(name).value for name in NODE_PARAMS}
        self._params_dirty = False
        self.add_on_set_parameters_callback(self._on_set_parameters)
        mode = self.cfg["time_mode"]
        if mode not in ("lockstep", "realtime"):
            raise ValueError(f"time_mode {mode!r}: expected lockstep or realtime")
        self.lockstep = mode == "lockstep"

        self.pub_state = self.create_publisher(StageState, "stage/state", STREAM_QOS)
        self.pub_truth = self.create_publisher(StageTruth, "stage/truth", STREAM_QOS)
        self.pub_clock = self.create_publisher(Clock, "/clock", 10)
        self.pub_timing = self.create_publisher(TimingStats, "stage/timing", 10)
        self.create_subscription(CurrentCommand, "stage/current_command", self._on_command,
                                 STREAM_QOS)
        self.create_service(ResetStage, "stage/reset", self._on_reset)
        self.create_service(Trigger, "stage/release", self._on_release)
        self.create_service(SetFrictionCondition, "stage/set_friction", self._on_friction)

        self._lock = threading.Lock()
        self.k = 0  # global sample index: never goes backwards
        self._held = False
        self._condition = self.cfg["friction_condition"]
        self.plant = self._build_plant(self._condition)
        self.plant.reset(self.cfg["initial_position_m"])
        self._counters = dict(late=0, missing=0, watchdog=0, bad=0)
        self._lat_sum, self._lat_max, self._lat_n = 0.0, 0.0, 0
        self._sent_wall = time.perf_counter()
        self._stats_wall = (time.perf_counter(), 0)
        self._latest_cmd: tuple[int, float] | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.get_logger().info(
            f"ballscrew_sim up: {mode}, friction {self._condition}, "
            f"x0 {self.plant.sample().x_m * 1e3:.3f} mm, seed {self.plant.seed}")
        if self.lockstep:
            self.create_timer(0.1, self._lockstep_watch)
            self._publish_sample()
        else:
            self._thread = threading.Thread(target=self._realtime_loop, daemon=True)
            self._thread.start()

    # -- parameters -----------------------------------------------------------------
    def _stage_values(self, overrides: dict | None = None) -> dict[str, float]:
        names = flat_params(StageParams())
        vals = {n: self.get_parameter(n).value for n in names}
        vals.update(overrides or {})
        return vals

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = {p.name: p.value for p in params}
        try:
            stage = {k: v for k, v in changes.items() if k in flat_params(StageParams())}
            if stage:
                from_flat(self._stage_values(stage))
            if "friction_condition" in changes:
                friction_condition(StageParams(), str(changes["friction_condition"]))
            if "time_mode" in changes and hasattr(self, "lockstep"):
                return SetParametersResult(successful=False,
                                           reason="time_mode is fixed at start-up")
            for name in ("watchdog_samples", "clock_every", "stats_every"):
                if name in changes and not int(changes[name]) >= 1:
                    raise ValueError(f"{name} must be >= 1")
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.cfg.update({k: v for k, v in changes.items() if k in NODE_PARAMS})
        if stage or "seed" in changes or "warm_up_energy_j" in changes:
            self._params_dirty = True  # a new plant at the next reset
        return SetParametersResult(successful=True)

    def _build_plant(self, condition: str) -> BallscrewPlant:
        base = from_flat(self._stage_values())
        return BallscrewPlant(
            friction_condition(base, condition), seed=int(self.cfg["seed"]),
            warm_up_energy_j=float(self.cfg["warm_up_energy_j"]),
        )

    # -- publishing -----------------------------------------------------------------
    def _publish_sample(self) -> None:
        s = self.plant.sample()
        k = self.k
        stamp = _stamp(k * self.plant.params.sample_period_s)
        msg = StageState()
        msg.header.stamp = stamp
        msg.sample_index = k
        msg.position_m = s.laser_m
        msg.encoder_count = s.encoder_count
        msg.current_a = s.current_a
        msg.amplifier_saturated = s.saturated
        msg.travel_limit_active = bool(s.fault)
        msg.fault = s.fault
        self.pub_state.publish(msg)
        self._sent_wall = time.perf_counter()
        if self.cfg["publish_truth"]:
            self.pub_truth.publish(self._truth(s, stamp, k))
        if k % int(self.cfg["clock_every"]) == 0:
            self.pub_clock.publish(Clock(clock=stamp))
        if k % int(self.cfg["stats_every"]) == 0:
            self._publish_timing(stamp, k)

    def _truth(self, s, stamp: Time, k: int) -> StageTruth:
        p = self.plant.params
        r = p.screw_ratio_m_per_rad
        t = StageTruth()
        t.header.stamp = stamp
        t.sample_index = k
        t.table_position_m, t.table_velocity_m_s = s.x_m, s.v_m_s
        t.motor_angle_rad, t.motor_velocity_rad_s = s.theta_rad, s.omega_rad_s
        t.screw_position_m, t.screw_velocity_m_s = r * s.theta_rad, r * s.omega_rad_s
        t.friction_torque_n_m = s.friction_nm
        t.viscous_torque_n_m = p.viscous_nms_per_rad * s.omega_rad_s
        t.screw_nut_force_n = s.nut_force_n
        t.friction_state = float(self.plant.z)
        t.friction_condition = self._condition
        return t

    def _publish_timing(self, stamp: Time, k: int) -> None:
        wall0, k0 = self._stats_wall
        now = time.perf_counter()
        m = TimingStats()
        m.header.stamp = stamp
        m.time_mode = "lockstep" if self.lockstep else "realtime"
        m.samples = k
        m.late_commands = self._counters["late"]
        m.missing_commands = self._counters["missing"]
        m.watchdog_trips = self._counters["watchdog"]
        m.max_command_latency_s = self._lat_max
        m.mean_command_latency_s = self._lat_sum / self._lat_n if self._lat_n else 0.0
        dt = now - wall0
        m.real_time_factor = (k - k0) * self.plant.params.sample_period_s / dt if dt > 0 else 0.0
        self._stats_wall = (now, k)
        self.pub_timing.publish(m)

    # -- commands ---------------------------------------------------------------------
    def _valid_current(self, msg: CurrentCommand) -> bool:
        if math.isfinite(msg.current_a):
            return True
        self._counters["bad"] += 1
        self.get_logger().error(
            f"refused non-finite current command {msg.current_a!r} A for sample "
            f"{msg.sample_index}; applying 0 A", throttle_duration_sec=1.0)
        msg.current_a = 0.0
        return False

    def _on_command(self, msg: CurrentCommand) -> None:
        self._valid_current(msg)
        lat = time.perf_counter() - self._sent_wall
        if not self.lockstep:
            self._latest_cmd = (int(msg.sample_index), msg.current_a)
            return
        with self._lock:
            if self._held or msg.sample_index != self.k:
                return  # a duplicate, or an answer to an older sample
            self._lat_sum += lat
            self._lat_n += 1
            self._lat_max = max(self._lat_max, lat)
            self.plant.step(msg.current_a)
            self.k += 1
            self._publish_sample()

    def _lockstep_watch(self) -> None:
        """Lockstep holds while nobody answers; resend the sample in case it was lost."""
        with self._lock:
            if self._held:
                return
            waited = time.perf_counter() - self._sent_wall
            if waited > float(self.cfg["lockstep_resend_s"]):
                self._counters["missing"] += 1
                self.get_logger().warn(
                    f"lockstep: no command for sample {self.k} after {waited:.1f} s; "
                    "holding and resending", throttle_duration_sec=5.0)
                self._publish_sample()

    def _realtime_loop(self) -> None:
        T = self.plant.params.sample_period_s
        next_t = time.perf_counter()
        last_seen = -1
        since_cmd = 0
        while not self._stop.is_set():
            next_t += T
            with self._lock:
                cmd = self._latest_cmd
                if cmd is not None and cmd[0] != last_seen:
                    if cmd[0] < self.k - 1:
                        self._counters["late"] += 1
                    last_seen, since_cmd, current = cmd[0], 0, cmd[1]
                else:
                    self._counters["missing"] += 1
                    since_cmd += 1
                    current = cmd[1] if cmd is not None else 0.0
                limit = int(self.cfg["watchdog_samples"])
                if since_cmd >= limit:
                    if since_cmd == limit:
                        self._counters["watchdog"] += 1
                        self.get_logger().error("watchdog: no command, current set to 0 A")
                    current = 0.0
                if not self._held:
                    self.plant.step(current)
                    self.k += 1
                    self._publish_sample()
            delay = next_t - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
            elif delay < -0.05:
                next_t = time.perf_counter()  # fell far behind: do not try to catch up

    # -- services ---------------------------------------------------------------------
    def _on_reset(self, req: ResetStage.Request, res: ResetStage.Response):
        with self._lock:
            x0 = req.position_m
            try:
                if self._params_dirty:
                    new = self._build_plant(self._condition)
                    new.reset(x0)
                    self.plant, self._params_dirty = new, False
                else:
                    self.plant.reset(x0, keep_warmth=not req.reset_friction_state)
            except ValueError as exc:
                res.success, res.message = False, f"reset refused: {exc}"
                return res
            self.k += 1  # the first sample after the reset gets a fresh index
            res.sample_index = self.k
            res.laser_position_m = self.plant.sample().laser_m
            self._held = bool(req.hold) and self.lockstep
            res.held = self._held
            res.success = True
            res.message = f"stage at rest at {x0 * 1e3:.6f} mm, sample {self.k}"
            if not self._held and self.lockstep:
                self._publish_sample()
        self.get_logger().info(res.message + (" (held)" if res.held else ""))
        return res

    def _on_release(self, _req, res: Trigger.Response):
        with self._lock:
            if not self._held:
                res.success, res.message = True, "not held"
                return res
            self._held = False
            self._publish_sample()
        res.success, res.message = True, f"released at sample {self.k}"
        return res

    def _on_friction(self, req: SetFrictionCondition.Request, res):
        name = req.condition
        try:
            params = friction_condition(from_flat(self._stage_values()), name)
            if req.override_values:
                params = from_flat({**flat_params(params),
                                    "friction.coulomb_nm": req.tfmax_n_m,
                                    "viscous_nms_per_rad": req.csd_n_m_s_per_rad})
        except ValueError as exc:
            res.success, res.message = False, str(exc)
            return res
        with self._lock:
            x = self.plant.sample().x_m
            self.plant = BallscrewPlant(params, seed=self.plant.seed,
                                        warm_up_energy_j=self.plant.warm_up_energy_j)
            self.plant.reset(min(max(x, params.travel_min_m), params.travel_max_m))
            self._condition = name
            self.k += 1
            if self.lockstep and not self._held:
                self._publish_sample()
        res.success, res.condition = True, name
        res.tfmax_n_m = params.friction.coulomb_nm
        res.csd_n_m_s_per_rad = params.viscous_nms_per_rad
        res.message = f"friction {name}: Tfmax {res.tfmax_n_m} N m, Csd {res.csd_n_m_s_per_rad}"
        return res

    def destroy_node(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
        super().destroy_node()


def main(args=None) -> int:
    """Spin on rclpy's EventsExecutor (C++; several times less overhead per callback than
    the SingleThreadedExecutor, which decides the lockstep rate); NCTF_EXECUTOR=single
    selects the classic one."""
    rclpy.init(args=args)
    node = None
    executor = (SingleThreadedExecutor() if os.environ.get("NCTF_EXECUTOR") == "single"
                else EventsExecutor())
    try:
        node = SimNode()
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
