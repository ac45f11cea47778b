"""The controller's per-sample logic without ROS: which current answers each stage
sample, and what that sample does to the runs the tuner armed.

The controller node decodes stage/state, calls ControlLoop.on_sample under its lock and
publishes the answer; tests drive it directly. Per sample:
- the sample resent by a lockstep stage (same index) gets the same answer again;
- an index that goes back is a restarted simulator: a run in progress ends with that
  fault, an armed one ends unstarted (its start index was on the old timeline);
- a new StageState.reset_count is a stage reset: a run in progress ends with that fault;
- an index that jumps without a reset is samples this controller missed (realtime: it
  fell behind and the stage held the last command), held in the run's trace and counted;
- the armed run starts at its start index, with its own set-up, and restores the
  controller's set-up when it ends.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

from .control_law import ControllerCore
from .nct import Nct
from .runs import Run, RunBook
from .stage import ControlSetup


class LoopLog(Protocol):
    """Where the loop reports what happened: the node's rclpy logger, called from the loop
    itself (rclpy keys a message's throttle to the line that logs it, so an adapter in
    between would give every message one call site and one throttle)."""

    def info(self, msg: str) -> None: ...

    def warn(self, msg: str, *, throttle_duration_sec: float | None = None) -> None: ...

    def error(self, msg: str, *, throttle_duration_sec: float | None = None) -> None: ...


class Answer(NamedTuple):
    """The command for one stage sample (a NamedTuple: made at every sample)."""

    current_a: float
    reference_m: float
    fresh: bool
    """False for a resent sample: the same answer again, nothing stepped."""


class ControlLoop:
    """See the module docstring. `core` runs the control law; `setup` is the controller's
    own set-up (a run replaces it while it goes)."""

    def __init__(self, core: ControllerCore, log: LoopLog) -> None:
        self.core = core
        self.log = log
        self.runs = RunBook()
        self.setup = ControlSetup.idle()
        self.nct: Nct | None = None
        self.reference_m: float | None = None
        """The reference outside runs; None: hold the position of the next sample."""
        self.missed_samples = 0
        """Realtime: stage samples never received, since start-up."""
        self.last_k = -1
        self.last_cmd = 0.0
        self.last_resets = -1
        """StageState.reset_count of sample last_k."""
        self._last_ref = 0.0
        self._restore: ControlSetup | None = None
        self._stage_seen = False

    @property
    def stage_seen(self) -> bool:
        return self._stage_seen

    def apply(self, setup: ControlSetup) -> None:
        """Configure the control law (ValueError: refused, nothing changed)."""
        self.core.configure(**setup.kwargs())
        self.setup = setup

    def restart_here(self) -> None:
        """Hold the position measured at the next sample and restart the velocity
        estimate there (after a mode or gain change)."""
        self.reference_m = None
        self.last_k = -1

    def on_sample(self, k: int, x: float, current_a: float, saturated: bool, fault: str,
                  resets: int) -> Answer:
        """The answer to stage sample k (table at x m; current_a applied over the last
        interval, saturated, fault: the stage's; resets: its reset count)."""
        if not self._stage_seen:
            self._stage_seen = True
            self.log.info(f"first stage sample: {k} (table at {x * 1e3:.3f} mm); "
                          "answering each")
        if k == self.last_k:
            return Answer(self.last_cmd, self._last_ref, False)
        restarted = 0 <= k < self.last_k  # the simulator's index never goes back
        if restarted and self.runs.armed is not None:
            self.fail_armed(f"simulator restarted (sample index went back from "
                            f"{self.last_k} to {k}) after the run was armed")
        periods = 1
        reset = self.last_k >= 0 and resets != self.last_resets
        if self.runs.due(k):
            self._start_run(x, k)
        elif self.last_k >= 0 and k > self.last_k + 1 and not reset:
            periods = k - self.last_k  # lockstep is reliable: none go missing there
            self._missed(periods - 1)
        elif k != self.last_k + 1 or reset:
            if self.last_k >= 0:
                why = (f"simulator restarted (sample index went back from {self.last_k}"
                       f" to {k})" if restarted else
                       f"stage reset mid-run (sample {self.last_k} -> {k})")
                if self.runs.run is not None:
                    self._finish_run(why)
                elif restarted:
                    self.log.warn(f"{why}; controller state reset")
            self.core.reset(x)  # first sample seen, or the stage restarted
        run = self.runs.run
        ref = run.reference() if run is not None else self._hold_reference(x)
        try:
            u = self.core.step(x, ref, periods)
        except ValueError as exc:
            self.log.error(f"sample {k}: {exc}; commanding 0 A", throttle_duration_sec=1.0)
            u = 0.0
        self.last_k, self.last_cmd, self.last_resets, self._last_ref = k, u, resets, ref
        if run is not None:
            run.record(x, ref, u, current_a, saturated, self.core.state().frozen, fault)
            if run.done:
                self._finish_run("")
        return Answer(u, ref, True)

    def gains(self) -> tuple[float, float]:
        """(KP A s/m, KI A/m) in force: the going run's, else the controller's."""
        run = self.runs.run
        opts = (run.spec.setup if run is not None else self.setup).options
        return float(opts.get("kp", 0.0)), float(opts.get("ki", 0.0))

    # -- runs -------------------------------------------------------------------------
    def _missed(self, n: int) -> None:
        """Count n missed samples; a run in progress holds its last entry over them
        (and ends if they complete it)."""
        self.missed_samples += n
        self.log.warn(f"missed {n} stage sample(s) ({self.missed_samples} since "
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

    def _start_run(self, x: float, k: int) -> None:
        self._restore = self.setup
        run = self.runs.start(k)
        self.core.configure(**run.spec.setup.kwargs())
        self.core.reset(x)

    def _finish_run(self, fault: str) -> Run:
        run = self.runs.finish(fault)
        if fault:
            self.log.error(f"run {run.spec.run_id}: {fault}")
        self.reference_m = run.spec.reference_m[-1]
        self.apply(self._restore or ControlSetup.idle())
        return run

    def fail_armed(self, why: str) -> None:
        """End the armed run unstarted: its start index was on the timeline of a
        simulator that is gone, so it must not start on the new one's. Its trace (no
        samples, fault `why`) tells the tuner what happened."""
        run = self.runs.fail_armed(why)
        self.log.error(f"run {run.spec.run_id}: {run.fault}")

    def abort_run(self) -> str:
        """Idle is the safe stop and is never refused: it ends an armed or going run
        (its trace keeps what it has, with fault "aborted"); the run's id, or ""."""
        if self.runs.run is not None:
            return self._finish_run("aborted: controller set idle").spec.run_id
        return self.runs.disarm()
