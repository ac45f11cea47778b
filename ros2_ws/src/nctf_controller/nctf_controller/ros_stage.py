"""The Stage interface over the ROS graph: what the tuner drives experiments through.

Only topics and services a real stage would offer are used: stage/reset (with hold, so a
run can be armed before sample 0 is published), stage/run_until (a held lockstep stage
runs exactly the run's samples and holds again: nothing happens between runs, as in
process), stage/release (at the end of an experiment), stage/set_friction, and the
controller's trace services controller/start_run and controller/get_run. Calls are
made from the tuner's worker thread while the executor serves the responses on others.
"""

from __future__ import annotations

import itertools
import os
import threading
import time

import numpy as np
from nctf_common.qos import service_qos
from nctf_common.timing import SAMPLE_PERIOD_S
from nctf_msgs.msg import ExperimentMarker
from nctf_msgs.srv import GetRun, ResetStage, RunUntil, SetFrictionCondition, StartRun
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger

from .runs import change_points
from .stage import CancelledError, ControlSetup, RunRecord, StageError
from .tuner_replies import to_yaml

MARKER_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
"""Markers are few and matter: a recorder that joins late still gets them."""


REST_CHECK_S = 0.5
"""Stage time the idle controller records after a cancel, to see the table at rest at
0 A: from full speed (145 mm/s) at 0 A the table coasts about 15 mm and stops on
friction in about 0.5 s (in-process plant), so one or two such records."""
REST_CHECKS = 6
"""At most this many such records (3 s of stage time) before the cancel reports that the
table did not stop."""
REST_TOLERANCE_M = 1e-6
"""Movement over the last tenth of that check below which the table counts as at rest."""


class RosStage:
    """Stage implementation backed by the simulator and controller nodes."""

    sample_period_s = SAMPLE_PERIOD_S

    def __init__(self, node: Node, callback_group=None, service_timeout_s: float = 5.0,
                 min_real_time_factor: float = 0.02, stall_s: float = 3.0) -> None:
        self.node = node
        self.timeout_s = service_timeout_s
        self.stall_s = stall_s  # a run with no stage sample for this long has failed
        self.min_rtf = min_real_time_factor
        cg = callback_group
        def client(srv_type, name: str):
            return node.create_client(srv_type, name, callback_group=cg,
                                      qos_profile=service_qos())

        self._reset = client(ResetStage, "stage/reset")
        self._release = client(Trigger, "stage/release")
        self._run_until = client(RunUntil, "stage/run_until")
        self._friction = client(SetFrictionCondition, "stage/set_friction")
        self._start = client(StartRun, "controller/start_run")
        self._get = client(GetRun, "controller/get_run")
        self.pub_marker = node.create_publisher(ExperimentMarker, "experiment_markers",
                                                MARKER_QOS)
        self._pos = float("nan")
        self._next_index = -1
        self._held = False
        self._last_index = 0
        self._ids = itertools.count()
        self.group = ""  # the experiment the runs belong to (begin_group)
        self._group_id = ""  # its marker's run_id
        # samples of the group's runs so far, and how many the controller missed (realtime)
        self.samples_run = self.missed_samples = 0
        self.cancel = threading.Event()
        """Set by tuner/cancel; runs check it before they start and while they go."""

    def check_cancelled(self, where: str) -> None:
        """Raise CancelledError if tuner/cancel asked to stop: called between and during runs,
        so a long experiment stops within one poll of the controller (20 ms)."""
        if self.cancel.is_set():
            raise CancelledError(where)

    def call(self, client, request, timeout_s: float | None = None):
        """One service call on `client`, answered within timeout_s (default: the
        stage's), else StageError naming the service and the node behind it."""
        timeout_s = self.timeout_s if timeout_s is None else timeout_s
        name = client.service_name  # resolved: "/stage/reset", or under a namespace
        who = {"stage": "simulator", "controller": "controller",
               "recorder": "recorder"}.get(name.split("/")[-2], "node")
        if not client.wait_for_service(timeout_sec=timeout_s):
            raise StageError(f"service {name} is not available within "
                             f"{timeout_s} s: {who} not up (stopped or restarting?)")
        done = threading.Event()
        future = client.call_async(request)
        future.add_done_callback(lambda _f: done.set())
        if not done.wait(timeout_s):
            client.remove_pending_request(future)
            raise StageError(f"service {name} did not answer within {timeout_s} s:"
                             f" {who} not answering (stopped or restarted?)")
        res = future.result()
        if hasattr(res, "success") and not res.success and client is not self._get:
            raise StageError(f"{name}: {res.message}")
        return res

    # -- Stage interface ------------------------------------------------------------
    def move_to_rest(self, x_m: float, cold: bool = False) -> None:
        self.check_cancelled("before a stage reset")
        res = self.call(self._reset, ResetStage.Request(position_m=float(x_m), hold=True,
                                                        reset_friction_state=bool(cold)))
        self._pos = res.laser_position_m
        self._next_index = int(res.sample_index)
        self._held = bool(res.held)

    def position_m(self) -> float:
        return self._pos

    def set_friction(self, condition: str) -> None:
        self.check_cancelled("before a friction change")
        self.call(self._friction, SetFrictionCondition.Request(condition=condition))

    def run(self, setup: ControlSetup, reference_m: np.ndarray) -> RunRecord:
        self.check_cancelled("before a run")
        return self._run(setup, reference_m, cancellable=True)

    def _run(self, setup: ControlSetup, reference_m: np.ndarray,
             cancellable: bool) -> RunRecord:
        """One run (Stage.run); `cancellable`: stop waiting for it once tuner/cancel asks
        (the run goes on until the controller is set idle: stop_at_rest)."""
        ref = np.asarray(reference_m, dtype=float)
        if ref.ndim != 1 or ref.size == 0 or not np.all(np.isfinite(ref)):
            raise ValueError("reference must be a non-empty 1-D array of finite positions")
        idx, levels = change_points(ref)
        o = setup.options
        nct = o.get("nct")
        run_id = f"{self.node.get_name()}-{os.getpid()}-{next(self._ids)}"  # unique per process
        req = StartRun.Request(
            run_id=run_id, mode=str(setup.mode), kp_a_s_per_m=float(o.get("kp", 0.0)),
            ki_a_per_m=float(o.get("ki", 0.0)), antiwindup=bool(o.get("antiwindup", True)),
            current_a=float(o.get("current_a", 0.0)),
            current_duration_s=float(min(o.get("duration_s", 0.0), 1e9)),
            nct_error_m=[] if nct is None else nct.e_knots.tolist(),
            nct_rate_m_s=[] if nct is None else nct.rate_knots.tolist(),
            nct_alpha_per_s=0.0 if nct is None else float(nct.alpha),
            reference_index=idx, reference_m=levels, n_samples=ref.size,
            start_index=self._next_index if self._held else -1,
        )
        self.call(self._start, req)
        hold_at = self._next_index + ref.size if self._held else None
        if hold_at is not None:  # lockstep: the run's samples, then held again
            self.call(self._run_until, RunUntil.Request(until_index=hold_at))
        deadline = time.monotonic() + 10.0 + ref.size * SAMPLE_PERIOD_S / self.min_rtf
        while True:
            res = self.call(self._get, GetRun.Request(run_id=run_id))
            if res.done:
                break
            if not res.success:
                raise StageError(f"controller lost run {run_id}: {res.message} "
                                 "(controller restarted?)")
            if res.since_last_sample_s > self.stall_s:
                raise StageError(
                    f"run {run_id}: simulator not answering: no stage sample for "
                    f"{res.since_last_sample_s:.1f} s after {res.samples_done} of {ref.size} "
                    "samples (simulator stopped or restarted?)")
            if time.monotonic() > deadline:
                raise StageError(
                    f"run {run_id} did not finish in time: is the simulator running?")
            if cancellable:
                self.check_cancelled(f"during run {run_id} after {res.samples_done} of "
                                     f"{ref.size} samples")
            time.sleep(0.02)
        rec = RunRecord(
            t_s=np.asarray(res.time_s), laser_m=np.asarray(res.position_m),
            reference_m=np.asarray(res.reference_m), command_a=np.asarray(res.command_a),
            current_a=np.asarray(res.current_a), saturated=np.asarray(res.saturated, bool),
            frozen=np.asarray(res.frozen, bool), fault=res.fault,
            start_index=int(res.start_index), missed_samples=int(res.missed_samples),
        )
        self.samples_run += rec.t_s.size
        self.missed_samples += rec.missed_samples
        if rec.missed_samples:
            self.node.get_logger().warn(
                f"run {run_id}: the controller missed {rec.missed_samples} of {ref.size} "
                "samples (realtime; held in the trace): use lockstep for exact numbers")
        if rec.t_s.size != ref.size:
            raise StageError(f"run {run_id} ended after {rec.t_s.size} of {ref.size} samples: "
                             f"{rec.fault or 'stage restarted'}")
        if hold_at is not None:
            self._wait_held(hold_at)
            self._next_index = hold_at  # a next run without a reset starts where it holds
        self._pos = float(rec.laser_m[-1])
        self._last_index = rec.start_index + rec.t_s.size
        return rec

    def _wait_held(self, index: int) -> None:
        """The run is over when the controller has answered its last sample; the stage
        holds once it has applied that answer. Wait for that (about one lockstep step), so
        that the next reset cannot overtake the run's last step."""
        deadline = time.monotonic() + self.stall_s
        while True:
            res = self.call(self._run_until, RunUntil.Request(until_index=index))
            if res.sample_index >= index:
                return
            if time.monotonic() > deadline:
                raise StageError(f"the stage did not reach sample {index} after the run "
                                 f"(at {res.sample_index}): simulator stalled?")
            time.sleep(0.002)

    def stop_at_rest(self) -> RunRecord:
        """After a cancel, with the controller already idle (its run aborted): stop the
        lockstep stage where it is, then record REST_CHECK_S of stage time with the idle
        controller (a run of its own, as any other), so the table is seen at rest at 0 A.
        Lockstep: the stage holds after it. Realtime: it runs on, at rest, at 0 A."""
        if self._held:
            self._next_index = self._stop_soon()
        n = round(REST_CHECK_S / SAMPLE_PERIOD_S)
        for _ in range(REST_CHECKS):
            rec = self._run(ControlSetup.idle(), np.full(n, 0.0), cancellable=False)
            moved = float(np.ptp(rec.laser_m[-n // 10:]))
            if rec.current_a[-1] == 0.0 and moved <= REST_TOLERANCE_M:
                return rec
        raise StageError(f"the stage did not come to rest at 0 A after the cancel: "
                         f"{rec.current_a[-1]:g} A, {moved * 1e9:.0f} nm in the last "
                         f"{REST_CHECK_S * 100:g} ms of {REST_CHECKS * REST_CHECK_S:g} s")

    def _stop_soon(self) -> int:
        """Hold a lockstep stage that runs to the end of a cancelled run a few samples
        from now (stage/run_until to an index not yet reached replaces the hold index);
        return the index it holds at."""
        ahead = 50  # 10 ms of stage time; asked again if the stage got there first
        for _ in range(20):
            now = self.call(self._run_until, RunUntil.Request(until_index=0)).sample_index
            until = now + ahead
            res = self.call(self._run_until, RunUntil.Request(until_index=until))
            if res.sample_index < until:
                self._wait_held(until)
                return until
            ahead *= 2
        raise StageError("the stage did not stop after the cancel (stage/run_until)")

    @property
    def held(self) -> bool:
        """Lockstep: the stage is held (between runs, or after a cancel)."""
        return self._held

    def release(self) -> None:
        """Let a stage held between runs go on (the end of an experiment): in lockstep the
        graph then steps it again with whatever the controller does next."""
        if self._held:
            self.call(self._release, Trigger.Request())
            self._held = False

    def begin_group(self, kind: str) -> None:
        """Start an experiment: its runs are counted afresh and marked in the bag as
        belonging to `kind`."""
        self.group = kind
        self.samples_run = self.missed_samples = 0
        # unique in the bag: a second experiment of the same kind under one id was read
        # as a re-sent start marker and its runs given to the first
        self._group_id = f"{kind}-group-{max(self._next_index, self._last_index)}"
        self.mark_group(kind, "start", {}, True)

    def mark_group(self, kind: str, phase: str, result: dict, success: bool) -> None:
        """Marker around a whole experiment (a group of runs), at the latest sim time."""
        k = max(self._next_index, self._last_index)
        self._marker(kind, self._group_id, phase, {"group": kind},
                     result if phase == "stop" else None, success, k)

    def _marker(self, kind: str, run_id: str, phase: str, params: dict,
                result: dict | None, success: bool, k: int) -> None:
        m = ExperimentMarker(experiment=kind, run_id=run_id, phase=phase,
                             parameters_yaml=to_yaml(params),
                             result_yaml="" if result is None else to_yaml(result),
                             success=success)
        t = k * SAMPLE_PERIOD_S
        m.header.stamp.sec = int(t)
        m.header.stamp.nanosec = int(round((t - int(t)) * 1e9)) % 1_000_000_000
        self.pub_marker.publish(m)

    def observe(self, kind: str, params: dict, record: RunRecord, result: dict) -> None:
        """Mark the run in the bag: start and stop markers stamped with its sim times."""
        run_id = f"{kind}-{record.start_index}"
        p = {"start_index": record.start_index, "n_samples": int(record.t_s.size),
             "group": self.group, **params}
        end = record.start_index + record.t_s.size
        self._marker(kind, run_id, "start", p, None, True, record.start_index)
        self._marker(kind, run_id, "stop", p, result, not record.fault, end)
