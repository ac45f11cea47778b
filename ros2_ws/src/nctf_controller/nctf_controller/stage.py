"""The "stage" interface the experiments drive.

An experiment only needs four things from a stage: bring it to rest at a position,
choose its friction condition (emulator only), and run the controller in a given set-up
against a reference for n samples, getting the recorded signals back. The in-process
stage (in_process_stage.py) composes a plant core with the same ControllerCore the
controller node runs, so a run through the ROS graph in lockstep and a run there are the
same computation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .control_law import MODES, Mode
from .nct import Nct


class StageError(RuntimeError):
    """The stage or controller refused, or did not answer in time (ros_stage.RosStage)."""


class CancelledError(StageError):
    """The experiment was cancelled (tuner/cancel): raised between and during runs;
    `where` says at which point ("during run ... after 1200 of 5000 samples")."""

    def __init__(self, where: str) -> None:
        super().__init__(f"cancelled {where}")
        self.where = where


@dataclass(frozen=True)
class ControlSetup:
    """A controller configuration: a mode and the keyword arguments of
    ControllerCore.configure for it. Build it with the constructors below (each names
    what its mode takes); the mode is checked here, the values by configure."""

    mode: Mode
    options: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"unknown mode {self.mode!r}; valid: {', '.join(MODES)}")
        object.__setattr__(self, "mode", Mode(self.mode))

    @classmethod
    def idle(cls) -> ControlSetup:
        return cls(Mode.IDLE)

    @classmethod
    def open_loop(cls, current_a: float, duration_s: float = math.inf) -> ControlSetup:
        """current_a (A) for duration_s (s), then 0 A."""
        return cls(Mode.OPEN_LOOP, {"current_a": current_a, "duration_s": duration_s})

    @classmethod
    def p_nctf(cls, nct: Nct, kp: float) -> ControlSetup:
        """Proportional NCTF: kp in A s/m."""
        return cls(Mode.P_NCTF, {"nct": nct, "kp": kp})

    @classmethod
    def nctf(cls, nct: Nct, kp: float, ki: float, antiwindup: bool = True) -> ControlSetup:
        """PI NCTF: kp in A s/m, ki in A/m, the Eq. (6) antiwindup if asked."""
        return cls(Mode.NCTF, {"nct": nct, "kp": kp, "ki": ki, "antiwindup": antiwindup})

    def kwargs(self) -> dict[str, Any]:
        return {"mode": self.mode, **self.options}


@dataclass
class RunRecord:
    """Signals of one run, one entry per sample k = 0..n-1 (SI units)."""

    t_s: np.ndarray
    laser_m: np.ndarray
    reference_m: np.ndarray
    command_a: np.ndarray
    """Current commanded at sample k."""
    current_a: np.ndarray
    """Current the amplifier applied over the interval ending at sample k."""
    saturated: np.ndarray
    frozen: np.ndarray
    """The antiwindup froze the integrator at sample k."""
    fault: str = ""
    start_index: int = 0
    """Stage sample index of the run's first sample (0 in-process)."""
    missed_samples: int = 0
    """Samples the controller never got (realtime only); their entries hold the last
    received sample's values (a zero-order hold, as the stage held the command)."""

    @property
    def error_m(self) -> np.ndarray:
        return self.reference_m - self.laser_m


class Stage(Protocol):
    """What experiments need from a stage (emulated in-process, or through ROS)."""

    sample_period_s: float

    def move_to_rest(self, x_m: float, cold: bool = False) -> None:
        """Bring the table to rest at x_m [m] (the emulator resets; hardware homes).

        cold: also return the friction to its cold (Table 1) state: on hardware, let the
        stage cool to room temperature; the emulator has no cooling, so it resets its
        warm-up state. Otherwise the stage stays as warm as its runs have made it."""

    def position_m(self) -> float:
        """Last measured table position [m]."""

    def set_friction(self, condition: str) -> None:
        """Select a friction condition by name (emulator only)."""

    def run(self, setup: ControlSetup, reference_m: np.ndarray) -> RunRecord:
        """Run the controller in `setup` for len(reference_m) samples."""

    def observe(self, kind: str, params: dict, record: RunRecord, result: dict) -> None:
        """Told what each run was and what it gave (the ROS stage marks it in the bag)."""


def samples(duration_s: float, sample_period_s: float) -> int:
    """Number of samples in a duration, refusing non-finite or non-positive durations."""
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f"duration {duration_s!r} s must be a positive finite number")
    return max(1, round(duration_s / sample_period_s))
