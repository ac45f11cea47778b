"""The tuner's experiment lifecycle, without ROS: one experiment at a time, cancel,
errors as data, the result saved, marked and logged.

A second request while one runs is refused with the running one's name. tuner/cancel
sets the stage's cancel event (the stage checks it between and during runs) and answers
once the tuner is free, with how the experiment ended. A refused or failed experiment
answers with the reason and leaves the controller idle (0 A), like a drive after an
abort; a cancelled one also records the table at rest. The ROS side (recorder,
controller mode, progress topic, logger, parameters) comes in as callables, so that all
of this runs, and is tested, without a graph.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from .stage import CancelledError, RunRecord, StageError
from .tuner_replies import to_yaml

CANCEL_WAIT_S = 60.0
"""How long tuner/cancel waits for the experiment to stop (the controller set idle, the
table seen at rest: seconds) before it answers that it is still stopping."""


class SessionStage(Protocol):
    """What the lifecycle needs of the stage the experiments drive (RosStage)."""

    cancel: threading.Event
    samples_run: int
    missed_samples: int

    @property
    def held(self) -> bool: ...

    def begin_group(self, kind: str) -> None: ...

    def mark_group(self, kind: str, phase: str, result: dict, success: bool) -> None: ...

    def stop_at_rest(self) -> RunRecord: ...

    def release(self) -> None: ...


class Log(Protocol):
    """The node's logger (rclpy's has these)."""

    def info(self, message: str) -> Any: ...

    def warn(self, message: str) -> Any: ...

    def error(self, message: str) -> Any: ...


@dataclass(frozen=True)
class Ports:
    """The ROS side of the lifecycle; the calls to other nodes raise StageError when those
    refuse or do not answer."""

    record_start: Callable[[str], str]
    """Start recording experiment `name`: the bag's path, "" when not recording."""
    record_stop: Callable[[str], str]
    """Stop recording that bag; what it holds, in words, for the log."""
    set_idle: Callable[[], None]
    """Set the controller idle (0 A, its run aborted)."""
    progress: Callable[[str, str, float], None]
    """Tell experiment, message and the fraction done (tuner/progress)."""
    results_dir: Callable[[], str]
    """Where results are saved when the request names no folder (read at each save)."""


def stamped(name: str) -> str:
    """`name` prefixed with the local time: results and bags sort by when they were made."""
    return f"{time.strftime('%Y%m%d-%H%M%S')}-{name}"


def save_result(name: str, result: dict, folder: str) -> str:
    """Write the result as YAML in `folder` (made if missing); its absolute path."""
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{stamped(name)}.yaml"
    path.write_text(to_yaml(result))
    return str(path.resolve())


class ExperimentSession:
    """Runs the tuner's experiments one at a time; cancel() may be called from another
    thread while one runs."""

    def __init__(self, stage: SessionStage, ports: Ports, log: Log,
                 cancel_wait_s: float = CANCEL_WAIT_S) -> None:
        self.stage, self.ports, self.log = stage, ports, log
        self.cancel_wait_s = cancel_wait_s
        self._busy = threading.Lock()
        self._running = ""
        self._cancel_lock = threading.Lock()  # _running and the stage's cancel event
        self._outcome: tuple[str, bool, str] = ("", False, "")  # name, cancelled, message

    def run(self, name: str, res: Any, experiment: Callable[[], dict],
            output_dir: str = "") -> Any:
        """Run `experiment` as `name` unless another runs. It fills `res` (a service
        response) and returns the result to save; `res` gets success and message, and
        result_file if it has one (saved in output_dir, or results_dir if "")."""
        if not self._busy.acquire(blocking=False):
            res.success, res.message = False, f"busy: {self._running} is running"
            return res
        with self._cancel_lock:
            self.stage.cancel.clear()
            self._running = name
        t0 = time.monotonic()
        bag = ""
        cancelled = False
        try:
            bag = self.ports.record_start(name)
            self.stage.begin_group(name)
            self.ports.progress(name, "started", 0.0)
            result = experiment()
            self.stage.mark_group(name, "stop", result, True)
            res.success = True
            res.message = (f"{name} done in {time.monotonic() - t0:.1f} s"
                           + (f"; {res.message}" if res.message else "")
                           + self._missed_note())
            if hasattr(res, "result_file"):
                res.result_file = save_result(name, result,
                                              output_dir or self.ports.results_dir())
            self.log.info(f"{res.message}\n{to_yaml(result)}")
        except CancelledError as exc:
            cancelled = True
            res.success = False
            res.message = (f"{name} cancelled (tuner/cancel) {exc.where}, after "
                           f"{time.monotonic() - t0:.1f} s: {self._stop_after_cancel()}")
            self.log.warn(res.message)
            self.stage.mark_group(name, "stop", {"error": res.message, "cancelled": True},
                                  False)
        except (ValueError, StageError, RuntimeError) as exc:
            res.success, res.message = False, f"{name} refused or failed: {exc}"
            self.log.error(res.message)
            self.stage.mark_group(name, "stop", {"error": str(exc)}, False)
            self.make_safe()
        finally:
            self._record_stop(bag)
            if not cancelled:  # a cancelled lockstep stage stays held, at rest
                self._release_stage()
            self.ports.progress(name, res.message, 1.0)
            with self._cancel_lock:
                self._running = ""
                self._outcome = (name, cancelled, res.message)
            self._busy.release()
        return res

    def handler(self, name: str, fn: Callable[[Any, Any], dict]) -> Callable[[Any, Any], Any]:
        """A service callback running fn(request, response) as experiment `name`; its
        result is saved in the request's output_dir when that names a folder."""
        return lambda req, res: self.run(name, res, lambda: fn(req, res),
                                         getattr(req, "output_dir", ""))

    def cancel(self) -> tuple[bool, str]:
        """Stop the running experiment; once the tuner is free (or cancel_wait_s passed),
        whether it was cancelled and, if so, its own call's message."""
        with self._cancel_lock:
            name = self._running
            if not name:
                return False, "nothing to cancel: no experiment is running"
            self.stage.cancel.set()
        self.log.warn(f"tuner/cancel: stopping {name}")
        if not self._busy.acquire(timeout=self.cancel_wait_s):
            return False, (f"cancel asked, but {name} has not stopped within "
                           f"{self.cancel_wait_s:g} s; its own reply (and tuner/progress) "
                           "will say how it ended")
        self._busy.release()
        done, cancelled, message = self._outcome
        if cancelled and done == name:
            return True, message
        return False, f"nothing cancelled: {name} ended before the cancel took effect: {message}"

    def make_safe(self) -> None:
        """After a failure leave the stage idle (0 A), like a drive after an abort."""
        try:
            self.ports.set_idle()
        except StageError as exc:
            self.log.error(f"could not set the controller idle: {exc}")

    def _stop_after_cancel(self) -> str:
        """Controller idle (its run aborted), then the table recorded at rest at 0 A;
        what was done, in words, for the cancelled call's message."""
        self.make_safe()
        try:
            rec = self.stage.stop_at_rest()
        except StageError as exc:
            self.make_safe()  # idle again: it also ends a rest run left armed
            return f"controller set idle, but {exc}"
        held = ("; lockstep: the stage is held there (stage/release lets it run on)"
                if self.stage.held else "")
        return (f"controller idle, stage at rest at {rec.laser_m[-1] * 1e3:.6f} mm, "
                f"{rec.current_a[-1]:g} A{held}")

    def _missed_note(self) -> str:
        """Realtime: how much of the experiment's traces the controller never got."""
        s = self.stage
        if not s.missed_samples:
            return ""
        return (f"; realtime: the controller missed {s.missed_samples} of {s.samples_run} "
                "samples (held in the traces), so these numbers are rough: use lockstep")

    def _record_stop(self, bag: str) -> None:
        if bag:
            try:
                self.log.info(self.ports.record_stop(bag))
            except StageError as exc:
                self.log.error(f"recorder stop failed: {exc}")

    def _release_stage(self) -> None:
        """A lockstep stage is held between an experiment's runs; after it, let it go."""
        try:
            self.stage.release()
        except StageError as exc:
            self.log.error(f"could not release the stage: {exc}")
