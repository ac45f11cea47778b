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
