"""ROS 2 node of the emulated stage: the plant core at 5 kHz, like a real drive.

Publishes stage/state and stage/truth every sample, /clock (decimated) and
stage/timing; takes stage/current_command. Two time modes:
- lockstep: sample k is published, the command answering k is awaited, then one period
  is integrated. Event-driven (each command callback steps once), deterministic.
  If no command comes for `lockstep_resend_s`, the stage holds (does not move), counts
  a missing command, logs, publishes stage/timing and resends the sample. stage/reset
  with hold stops it on purpose (nothing published) until stage/release, or until
  stage/run_until lets it run to a given sample index and holds it there again: the
  tuner runs each of its runs so, and nothing happens to the stage between them.
- realtime: 5 kHz wall-clock ticks in the executor's own thread (no second Python
  thread fighting for the GIL) hold the last command (zero-order hold). Tick j applies
  the command answering sample j-1 (one sample of computation delay): one that is not
  there at tick j counts as missing at that tick, and if it comes later, as late. A
  watchdog drops the current to 0 A once `watchdog_samples` ticks passed without a
  fresh command (documented in docs/faults.md).
Sample index and sim time never go backwards: a reset moves the table, not the clock
(and bumps StageState.reset_count).
Physical parameters (Table 1, friction, sensors) take effect at the next reset.

The per-sample messages (stage/state, stage/truth) are packed straight into CDR bytes
and commands are taken as raw CDR (nctf_common.cdr, shared with the controller).
"""

from __future__ import annotations

import math
import os
import struct
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from nctf_common import cdr, intra_process, realtime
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
from nctf_msgs.msg import CurrentCommand, StageState, StageTruth, TimingStats
from nctf_msgs.srv import ResetStage, RunUntil, SetFrictionCondition
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from .drive import CommandStats, LockstepHold, RealtimeDrive
from .params import StageParams, condition_warms_up, flat_params, friction_condition, from_flat
from .plant import FAULT_NUMERICAL, BallscrewPlant

NODE_NAME = "ballscrew_sim"
NODE_PARAMS: dict[str, tuple[object, str]] = {
    "time_mode": ("lockstep", "lockstep (deterministic) or realtime (5 kHz wall clock)"),
    "seed": (0, "laser noise seed; the same seed gives the same run"),
    "initial_position_m": (10e-3, "table position at start-up and default reset (m)"),
    "friction_condition": ("cold", "cold, warm or tfmax_<N m> (Section 6)"),
    "warm_up_energy_j": (300.0, "friction energy that warms the stage by 1-1/e (J); 0 off"),
    "watchdog_samples": (50, "realtime: samples without a command before current -> 0"),
    "clock_every": (5, "publish /clock every N samples (5: 1 kHz)"),
    "publish_truth": (True, "publish stage/truth (ground truth for analysis)"),
    "truth_every": (1, "publish stage/truth every N samples (1: every sample)"),
    "stats_every": (500, "publish stage/timing every N samples"),
    "lockstep_resend_s": (0.5, "lockstep: republish the waiting sample after this wall time"),
    "stream_depth": (STREAM_DEPTH, "history of stage/state and stage/truth (samples): how "
                     "far a reliable reader outside the process may lag without loss "
                     "(default 5000; 100 in the composed stage); start-up only"),
}
READ_ONLY = ("time_mode", "stream_depth", "sample_period_s")

_INT_PARAMS = ("watchdog_samples", "clock_every", "stats_every", "truth_every")
"""Counts in samples, >= 1; read per sample from attributes, refreshed on a change."""


def _trial(params: StageParams) -> None:
    """Raise ValueError if a plant with these (valid, but maybe extreme) parameters cannot
    run: build it, read and step it once at mid travel. Found by fuzzing: e.g. a laser
    resolution of 5e-324 m overflows the count."""
    try:
        plant = BallscrewPlant(params, seed=0)
        plant.reset(0.5 * (params.travel_min_m + params.travel_max_m))
        plant.sample()
        plant.step(0.0)
        x = plant.sample()
        # and its messages can be written for a long run (10^9 samples: 2.3 days at 5 kHz)
        sec, nsec = cdr.sec_nsec(1e9 * params.sample_period_s)
        cdr.stage_state(sec, nsec, 10**9, x.laser_m, x.encoder_count, x.current_a,
                        x.saturated, False, "")
    except (ArithmeticError, ValueError, struct.error) as exc:
        raise ValueError(f"these stage parameters give a plant that cannot run: "
                         f"{exc or repr(exc)}") from exc


class SimNode(Node):
    """Wiring only: topics, parameters and services around a BallscrewPlant."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        for name, (default, desc) in NODE_PARAMS.items():
            if name == "stream_depth":
                default = stream_depth_default()  # shallow in the composed stage
            self.declare_parameter(name, default, ParameterDescriptor(
                description=desc, read_only=name in READ_ONLY))
        for name, value in flat_params(StageParams()).items():
            self.declare_parameter(name, value, ParameterDescriptor(
                description="stage parameter, SI (see ballscrew_sim/params.py); next reset",
                read_only=name in READ_ONLY))
        if self.get_parameter("sample_period_s").value != SAMPLE_PERIOD_S:
            raise ValueError(
                f"sample_period_s {self.get_parameter('sample_period_s').value!r} s: the "
                f"controller and the tuner run at {SAMPLE_PERIOD_S} s (5 kHz); the graph's "
                "period is fixed (the in-process core takes any)")
        self.cfg = {name: self.get_parameter(name).value for name in NODE_PARAMS}
        self._params_dirty = False
        self.add_on_set_parameters_callback(self._on_set_parameters)
        mode = self.cfg["time_mode"]
        if mode not in TIME_MODES:
            raise ValueError(f"time_mode {mode!r}: expected {' or '.join(TIME_MODES)}")
        self.lockstep = mode == "lockstep"

        stream = stream_qos(self.cfg["stream_depth"])
        self.pub_state = intra_process.publisher(self, StageState, "stage/state", stream)
        self.pub_truth = intra_process.publisher(self, StageTruth, "stage/truth", stream)
        # /clock deep too (5 s at 1 kHz): with depth 10 a recorder lagging 10 ms lost clocks
        self.pub_clock = intra_process.publisher(
            self, Clock, "/clock", QoSProfile(depth=5000, reliability=ReliabilityPolicy.RELIABLE))
        self.pub_timing = intra_process.publisher(self, TimingStats, "stage/timing", 10)
        intra_process.subscription(self, CurrentCommand, "stage/current_command",
                                   self._on_command, control_loop_qos(mode))
        self.create_service(ResetStage, "stage/reset", self._on_reset,
                            qos_profile=service_qos())
        self.create_service(Trigger, "stage/release", self._on_release,
                            qos_profile=service_qos())
        self.create_service(RunUntil, "stage/run_until", self._on_run_until,
                            qos_profile=service_qos())
        self.create_service(SetFrictionCondition, "stage/set_friction", self._on_friction,
                            qos_profile=service_qos())

        self._lock = threading.Lock()
        self.k = 0  # global sample index: never goes backwards
        self._resets = 0  # StageState.reset_count: resets (and friction changes) served
        self.hold = LockstepHold()
        self._failed = ""  # why the plant failed (the drive is off), until reset
        self._last_reading: tuple[float, int] = (0.0, 0)  # laser (m), encoder (counts)
        self._condition = self.cfg["friction_condition"]
        self._friction_values: tuple[float, float] | None = None  # set_friction's override
        self.plant = self._build_plant()
        self.plant.reset(self.cfg["initial_position_m"])
        self.stats = CommandStats()
        self._sent_wall = time.perf_counter()
        self._stats_wall = (time.perf_counter(), 0)
        self.drive = RealtimeDrive(int(self.cfg["watchdog_samples"]))
        self._refresh_counts()
        self.get_logger().info(
            f"ballscrew_sim up: {mode}, friction {self._condition}, "
            f"x0 {self.plant.sample().x_m * 1e3:.3f} mm, seed {self.plant.seed}")
        if self.lockstep:
            self.create_timer(0.1, self._lockstep_watch)
            self._publish_sample()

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
                _trial(from_flat(self._stage_values(stage)))
            if "friction_condition" in changes:
                friction_condition(StageParams(), str(changes["friction_condition"]))
            for name in _INT_PARAMS:
                if name in changes and not 1 <= int(changes[name]) <= 10**9:
                    raise ValueError(f"{name} must be in [1, 1e9]")
            if "lockstep_resend_s" in changes and not (
                    0.01 <= float(changes["lockstep_resend_s"]) <= 3600.0):
                raise ValueError("lockstep_resend_s must be in [0.01, 3600] s")
            if "initial_position_m" in changes and not math.isfinite(
                    float(changes["initial_position_m"])):
                raise ValueError("initial_position_m must be finite")
            if "warm_up_energy_j" in changes and not (
                    0.0 <= float(changes["warm_up_energy_j"]) < math.inf):
                raise ValueError("warm_up_energy_j must be finite and >= 0")
            if "seed" in changes and not 0 <= int(changes["seed"]) < 2**63:
                raise ValueError("seed must be in [0, 2^63)")
        except (ValueError, TypeError, ArithmeticError) as exc:
            return SetParametersResult(successful=False, reason=str(exc) or repr(exc))
        self.cfg.update({k: v for k, v in changes.items() if k in NODE_PARAMS})
        self._refresh_counts()
        if "friction_condition" in changes:
            self._condition = str(changes["friction_condition"])
            self._friction_values = None
        if stage or {"seed", "warm_up_energy_j", "friction_condition"} & changes.keys():
            self._params_dirty = True  # a new plant at the next reset
        return SetParametersResult(successful=True)

    def _refresh_counts(self) -> None:
        """The per-sample code reads these instead of converting cfg values each time."""
        self._publish_truth = bool(self.cfg["publish_truth"])
        (watchdog, self._clock_every, self._stats_every,
         self._truth_every) = (int(self.cfg[name]) for name in _INT_PARAMS)
        self.drive.watchdog_samples = watchdog

    def _friction_params(self, condition: str, values: tuple[float, float] | None
                         ) -> StageParams:
        """The stage parameters in force with a friction condition and, if given, explicit
        (Tfmax N m, Csd N m s/rad) values over it; validated."""
        params = friction_condition(from_flat(self._stage_values()), condition)
        if values is not None:
            params = from_flat({**flat_params(params), "friction.coulomb_nm": values[0],
                                "viscous_nms_per_rad": values[1]})
        return params

    def _build_plant(self) -> BallscrewPlant:
        """A plant of the parameters in force, this node's seed and friction condition; it
        warms up (warm_up_energy_j) only in the cold condition without explicit values."""
        warms = condition_warms_up(self._condition) and self._friction_values is None
        return BallscrewPlant(
            self._friction_params(self._condition, self._friction_values),
            seed=int(self.cfg["seed"]),
            warm_up_energy_j=float(self.cfg["warm_up_energy_j"]) if warms else 0.0,
        )

    # -- publishing -----------------------------------------------------------------
    def _publish_sample(self) -> None:
        """stage/state first (the controller waits for it), then the rest. After a plant
        failure (self._failed) the sensors' last readings are sent with 0 A and the
        fault `numerical`, and no stage/truth: the plant has no state left to give."""
        k = self.k
        sec, nsec = cdr.sec_nsec(k * self.plant.params.sample_period_s)
        if self._failed:
            s = None
            laser_m, enc = self._last_reading
            values = (laser_m, enc, 0.0, False, True, FAULT_NUMERICAL)
        else:
            s = self.plant.sample()
            enc = min(max(s.encoder_count, -2**63), 2**63 - 1)  # int64, whatever the plant
            self._last_reading = (s.laser_m, enc)
            values = (s.laser_m, enc, s.current_a, s.saturated, bool(s.fault), s.fault)
        self.pub_state.publish(cdr.stage_state(sec, nsec, k, *values, self._resets))
        self._sent_wall = time.perf_counter()
        if s is not None and self._publish_truth and k % self._truth_every == 0:
            self.pub_truth.publish(self._truth(s, sec, nsec, k))
        if k % self._clock_every == 0:
            self.pub_clock.publish(Clock(clock=Time(sec=sec, nanosec=nsec)))
        if k % self._stats_every == 0:
            self._publish_timing(Time(sec=sec, nanosec=nsec), k)

    def _truth(self, s, sec: int, nsec: int, k: int) -> bytes:
        p = self.plant.params
        r = p.screw_ratio_m_per_rad
        return cdr.stage_truth(sec, nsec, k, (
            s.x_m, s.v_m_s, s.theta_rad, s.omega_rad_s, r * s.theta_rad, r * s.omega_rad_s,
            s.friction_nm, p.viscous_nms_per_rad * s.omega_rad_s, s.nut_force_n,
            float(self.plant.z)), self._condition)

    def _publish_timing(self, stamp: Time, k: int) -> None:
        wall0, k0 = self._stats_wall
        now = time.perf_counter()
        m = TimingStats()
        m.header.stamp = stamp
        m.time_mode = "lockstep" if self.lockstep else "realtime"
        m.samples = k
        st = self.stats
        m.late_commands, m.missing_commands, m.watchdog_trips = st.late, st.missing, st.watchdog
        m.max_command_latency_s, m.mean_command_latency_s = st.latency_max_s, st.mean_latency_s
        dt = now - wall0
        m.real_time_factor = (k - k0) * self.plant.params.sample_period_s / dt if dt > 0 else 0.0
        self._stats_wall = (now, k)
        self.pub_timing.publish(m)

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
        lat = time.perf_counter() - self._sent_wall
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
            waited = time.perf_counter() - self._sent_wall
            if waited > float(self.cfg["lockstep_resend_s"]):
                self.stats.missing += 1
                self.get_logger().warn(
                    f"lockstep: no command for sample {self.k} after {waited:.1f} s; "
                    "holding and resending", throttle_duration_sec=5.0)
                self._publish_sample()
                sec, nsec = cdr.sec_nsec(self.k * self.plant.params.sample_period_s)
                self._publish_timing(Time(sec=sec, nanosec=nsec), self.k)

    def realtime_tick(self) -> None:
        """One 5 kHz tick: apply the command answering the last published sample (or hold
        the last one: missing; RealtimeDrive decides), integrate one period, publish the
        next sample."""
        with self._lock:
            tick = self.drive.tick(self.k)
            d = self.drive
            if tick.stream:
                self.get_logger().info(
                    f"commands {tick.stream}: answering sample {d.last_answering}, taken at "
                    f"tick {d.taken_at_tick} after {tick.without_ticks} ticks without")
            self.stats.missing += tick.missing
            if tick.tripped:
                self.stats.watchdog += 1
                self.get_logger().error(
                    f"watchdog: no command for {d.watchdog_samples} samples, current set to "
                    f"0 A at tick {self.k + 1} (last command, answering sample "
                    f"{d.last_answering}, taken at tick {d.taken_at_tick})")
            self._advance(tick.current_a)

    def _advance(self, current_a: float) -> None:
        """Step the plant one sample and publish it. A plant that fails numerically
        (extreme parameters the trial let through) does not kill the node: as a drive
        that trips, it applies 0 A from then on while the samples go on with the last
        readings and the fault `numerical`, so a run under way ends with that fault
        instead of waiting for samples. The services go on; stage/release and
        stage/run_until refuse to start anything new, with the reason, until
        stage/reset recovers."""
        if self._failed:
            self.k += 1
            self._publish_sample()
            return
        try:
            self.plant.step(current_a)
            self.k += 1
            self._publish_sample()
        except (ArithmeticError, ValueError) as exc:
            self._failed = (f"the plant failed at sample {self.k}: {exc or repr(exc)}; "
                            "the drive is off (fault numerical) until stage/reset")
            self.get_logger().error(self._failed)
            self._publish_sample()  # this index again (or first), now with the fault

    # -- services ---------------------------------------------------------------------
    def _on_reset(self, req: ResetStage.Request, res: ResetStage.Response):
        with self._lock:
            x0 = req.position_m
            try:
                if self._params_dirty:
                    new = self._build_plant()
                    if not req.reset_friction_state:  # the stage stays as warm as it was
                        new.friction_energy_j = self.plant.friction_energy_j
                    new.reset(x0, keep_warmth=True)
                    new.sample()
                    self.plant, self._params_dirty = new, False
                else:
                    self.plant.reset(x0, keep_warmth=not req.reset_friction_state)
                    self.plant.sample()
            except (ValueError, ArithmeticError) as exc:
                res.success, res.message = False, f"reset refused: {exc or repr(exc)}"
                return res
            self._after_reset()
            self.hold.reset(bool(req.hold) and self.lockstep)
            res.sample_index = self.k
            res.laser_position_m = self.plant.sample().laser_m
            res.held = self.hold.held
            res.success = True
            res.message = f"stage at rest at {x0 * 1e3:.6f} mm, sample {self.k}"
            if not self.hold.held and self.lockstep:
                self._publish_sample()
        self.get_logger().info(res.message + (" (held)" if res.held else ""))
        return res

    def _after_reset(self) -> None:
        """The table was put at rest (a reset, or a friction change that rebuilds the
        plant): the next sample gets a fresh index and a new StageState.reset_count,
        which is how the controller tells a reset from samples it missed."""
        self.k += 1
        self._resets += 1
        self._failed = ""

    def _on_release(self, _req, res: Trigger.Response):
        with self._lock:
            if self._failed:
                res.success, res.message = False, f"release refused: {self._failed}"
                return res
            if not self.hold.release():
                res.success, res.message = True, "not held"
                return res
            self._publish_sample()
        res.success, res.message = True, f"released at sample {self.k}"
        return res

    def _on_run_until(self, req: RunUntil.Request, res: RunUntil.Response):
        with self._lock:
            res.sample_index = self.k
            if not self.lockstep:
                res.success, res.message = False, (
                    "stage/run_until refused: time_mode is realtime (the wall clock runs "
                    "the stage); it needs lockstep")
                return res
            if self._failed:
                res.success, res.message = False, f"run_until refused: {self._failed}"
                return res
            until = int(req.until_index)
            was_held = self.hold.run_until(until, self.k)
            if was_held is None:  # got there already: a repeat, or nothing to run
                res.success, res.message = True, f"at sample {self.k}, not before {until}"
                return res
            if was_held:
                self._publish_sample()
        res.success, res.message = True, f"running from sample {res.sample_index} to {until}"
        return res

    def _on_friction(self, req: SetFrictionCondition.Request, res):
        name = req.condition
        values = (req.tfmax_n_m, req.csd_n_m_s_per_rad) if req.override_values else None
        try:
            params = self._friction_params(name, values)
            _trial(params)
        except (ValueError, ArithmeticError) as exc:
            res.success, res.message = False, str(exc) or repr(exc)
            return res
        with self._lock:
            x = self.plant.sample().x_m
            self._condition, self._friction_values = name, values
            self.plant = self._build_plant()
            self._params_dirty = False  # the new plant has the current parameters
            self.plant.reset(min(max(x, params.travel_min_m), params.travel_max_m))
            self._after_reset()
            if self.lockstep and not self.hold.held:
                self._publish_sample()
        res.success, res.condition = True, name
        res.tfmax_n_m = params.friction.coulomb_nm
        res.csd_n_m_s_per_rad = params.viscous_nms_per_rad
        res.message = (f"friction {name}: Tfmax {res.tfmax_n_m} N m, Csd {res.csd_n_m_s_per_rad}"
                       + ("; warms up as it runs" if self.plant.warm_up_energy_j > 0.0
                          else "; held"))
        return res


def spin_realtime(executor, node: SimNode, stop: threading.Event) -> None:
    """Realtime: ticks at 5 kHz of wall time between executor events, in one thread.

    Between ticks the executor waits for events (commands, services) until the next
    tick is due; a tick that is due runs first, and then one waiting event is served
    even when the loop is behind: the controller sends one command per tick, so that
    keeps the event queue from growing without bound on a loaded machine (services
    and commands starved for minutes before). Fallen far behind (>50 ms, e.g. the
    machine stalled), the schedule restarts from now rather than racing to catch up."""
    if node.lockstep:
        return  # event-driven: the plain spin serves it
    for line in realtime.tune_loop_thread():
        node.get_logger().info(f"realtime loop: {line}")
    T = node.plant.params.sample_period_s
    next_t = time.perf_counter() + T
    while rclpy.ok() and not stop.is_set():
        now = time.perf_counter()
        if now >= next_t:
            node.realtime_tick()
            # composed: the controller's answer to this sample is computed now, inside
            # the tick (nothing queued otherwise)
            intra_process.drain()
            next_t += T
            if now - next_t > 0.05:
                next_t = now + T
            executor.spin_once(timeout_sec=0.0)
            continue
        intra_process.spin_once(executor, next_t - now)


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
