"""One controller run: set-up, piecewise-constant reference schedule and its trace.

A run is what the tuner asks of the controller: from a start sample, n samples with a
given set-up and reference, every sample recorded (as a real drive's trace buffer).
The controller node and the in-process stage both step runs through `Run`, so the
schedule lookup and the trace are one implementation.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from .stage import ControlSetup, RunRecord


def change_points(reference_m: np.ndarray) -> tuple[list[int], list[float]]:
    """Compress a per-sample reference into (sample offsets, levels) where it changes."""
    ref = np.asarray(reference_m, dtype=float)
    idx = np.flatnonzero(np.r_[True, ref[1:] != ref[:-1]])
    return idx.tolist(), ref[idx].tolist()


MAX_RUN_SAMPLES = 3_000_000
"""Longest run a controller arms: 600 s at 5 kHz, the tuner's longest experiment (a
warm-up of up to 600 s); its trace takes about 130 MB. A longer one is refused at arming
rather than failing to allocate in the sample path."""


@dataclass
class RunSpec:
    run_id: str
    setup: ControlSetup
    reference_index: list[int]
    reference_m: list[float]
    n_samples: int
    request: tuple = ()
    """The request that armed it, field by field (the controller tells a retry from a new
    run that reuses the id by it)."""

    def validate(self) -> RunSpec:
        """Raise ValueError with a reason for anything a controller must not run."""
        if not 1 <= self.n_samples <= MAX_RUN_SAMPLES:
            raise ValueError(f"n_samples {self.n_samples} must be in [1, {MAX_RUN_SAMPLES}] "
                             "(600 s at 5 kHz)")
        if len(self.reference_index) != len(self.reference_m) or not self.reference_index:
            raise ValueError("reference_index and reference_m must be equal, non-empty lists")
        if self.reference_index[0] != 0:
            raise ValueError("the first reference change point must be at offset 0")
        if any(b <= a for a, b in zip(self.reference_index, self.reference_index[1:],
                                      strict=False)):
            raise ValueError("reference change points must be strictly ascending")
        if not np.all(np.isfinite(self.reference_m)):
            raise ValueError("reference positions must be finite")
        return self


class Run:
    """A run in progress: reference at each offset, and the trace so far."""

    def __init__(self, spec: RunSpec, start_index: int) -> None:
        self.spec = spec
        self.start_index = start_index
        self.i = 0
        self.fault = ""
        self.missed = 0
        n = spec.n_samples
        self._cols = np.zeros((5, n))  # laser, reference, command, current, unused
        self._sat = np.zeros(n, dtype=bool)
        self._frozen = np.zeros(n, dtype=bool)

    @property
    def done(self) -> bool:
        return self.i >= self.spec.n_samples

    def reference(self, offset: int | None = None) -> float:
        """Reference at `offset` (default: the present one); zero-order hold between
        change points."""
        j = bisect.bisect_right(self.spec.reference_index,
                                self.i if offset is None else offset) - 1
        return self.spec.reference_m[j]

    def record(self, laser_m: float, ref_m: float, command_a: float, current_a: float,
               saturated: bool, frozen: bool, fault: str) -> None:
        i = self.i
        c = self._cols
        c[0, i], c[1, i], c[2, i], c[3, i] = laser_m, ref_m, command_a, current_a
        self._sat[i] = saturated
        self._frozen[i] = frozen
        if fault:
            self.fault = fault
        self.i = i + 1

    def hold(self, n: int) -> None:
        """``n`` samples missed (realtime): repeat the last entry for each (the stage
        held the last command), the reference as scheduled, so that offsets stay sample
        indexes (the reference schedule and the time axis)."""
        i = self.i
        n = min(n, self.spec.n_samples - i)
        if n <= 0 or i == 0:
            return
        self._cols[:, i:i + n] = self._cols[:, i - 1:i]
        self._cols[1, i:i + n] = [self.reference(j) for j in range(i, i + n)]
        self._sat[i:i + n] = self._sat[i - 1]
        self._frozen[i:i + n] = self._frozen[i - 1]
        self.i = i + n
        self.missed += n

    def to_record(self, sample_period_s: float) -> RunRecord:
        n = self.i
        c = self._cols[:, :n]
        return RunRecord(
            t_s=np.arange(n) * sample_period_s, laser_m=c[0].copy(), reference_m=c[1].copy(),
            command_a=c[2].copy(), current_a=c[3].copy(), saturated=self._sat[:n].copy(),
            frozen=self._frozen[:n].copy(), fault=self.fault, missed_samples=self.missed,
        )


MAX_TRACES = 8
"""Finished runs whose traces a controller keeps for controller/get_run."""


class RunBook:
    """A controller's runs: at most one armed (waiting for its start sample) or going,
    and the traces of the last MAX_TRACES finished ones by run_id. Plain bookkeeping; the
    controller node holds its lock around every call and does the control side (the
    core's set-up, the logging)."""

    def __init__(self, max_traces: int = MAX_TRACES) -> None:
        self.max_traces = max_traces
        self.armed: tuple[RunSpec, int] | None = None
        """(spec, start sample index; -1: the next sample)."""
        self.run: Run | None = None
        self.traces: dict[str, Run] = {}

    @property
    def busy(self) -> bool:
        """A run is armed or going."""
        return self.armed is not None or self.run is not None

    def arm(self, spec: RunSpec, start_index: int) -> tuple[bool, str]:
        """Arm `spec` to start at `start_index`; (success, message). The same request
        again under its run_id is the same run (start_run is idempotent: in realtime it
        may have started, or ended, meanwhile); another request under a known run_id, or
        any run while one is armed or going, is refused."""
        known = [s for s in (self.armed[0] if self.armed else None,
                             self.run.spec if self.run else None,
                             self.traces[spec.run_id].spec if spec.run_id in self.traces
                             else None) if s is not None and s.run_id == spec.run_id]
        if known and known[0].request == spec.request:
            return True, f"run {spec.run_id} already armed"
        if known:
            return False, (f"run refused: run {spec.run_id} was armed with another request "
                           "(controller/get_run has its trace); give a new run_id")
        if self.busy:
            return False, "run refused: another run is armed or going"
        self.armed = (spec, start_index)
        return True, f"run {spec.run_id} armed ({spec.n_samples} samples)"

    def due(self, k: int) -> bool:
        """The armed run starts at sample `k`."""
        return self.armed is not None and (self.armed[1] < 0 or k >= self.armed[1])

    def start(self, k: int) -> Run:
        """Start the armed run at sample `k`."""
        spec, _ = self.armed
        self.armed = None
        self.run = Run(spec, k)
        return self.run

    def finish(self, fault: str = "") -> Run:
        """End the going run (with `fault` if not ""); its trace is kept."""
        run, self.run = self.run, None
        if fault:
            run.fault = fault
        self._keep(run)
        return run

    def fail_armed(self, why: str) -> Run:
        """End the armed run unstarted: its trace has no samples and the fault
        "not started: <why>"."""
        spec, start = self.armed
        self.armed = None
        run = Run(spec, start)
        run.fault = f"not started: {why}"
        self._keep(run)
        return run

    def disarm(self) -> str:
        """Forget the armed run (no trace: it never started); its run_id, or ""."""
        if self.armed is None:
            return ""
        run_id, self.armed = self.armed[0].run_id, None
        return run_id

    def lookup(self, run_id: str) -> tuple[Run | None, bool, int]:
        """(its finished trace or None, whether it is armed or going, samples done)."""
        going = (self.run is not None and self.run.spec.run_id == run_id) or (
            self.armed is not None and self.armed[0].run_id == run_id)
        progress = self.run.i if going and self.run is not None else 0
        return self.traces.get(run_id), going, progress

    def _keep(self, run: Run) -> None:
        self.traces[run.spec.run_id] = run
        while len(self.traces) > self.max_traces:
            self.traces.pop(next(iter(self.traces)))
