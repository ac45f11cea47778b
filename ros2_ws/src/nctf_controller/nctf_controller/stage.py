"""The "stage" interface the experiments drive, and its in-process implementation.

An experiment only needs four things from a stage: bring it to rest at a position,
choose its friction condition (emulator only), and run the controller in a given set-up
against a reference for n samples, getting the recorded signals back. The in-process
stage here composes a plant core with the same ControllerCore the controller node runs,
so a run through the ROS graph in lockstep and a run here are the same computation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from .control_law import ControllerCore


@dataclass(frozen=True)
class ControlSetup:
    """A controller configuration: the keyword arguments of ControllerCore.configure."""

    mode: str
    options: dict[str, Any] = field(default_factory=dict)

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


class InProcessStage:
    """A plant core and a ControllerCore stepped together in this process.

    `plant` is any object with sample(), step(current) and reset(x) as
    ballscrew_sim.plant.BallscrewPlant has; `make_plant(condition)` (optional) builds a
    plant for a friction condition, so set_friction can swap it.
    """

    def __init__(self, plant: Any, make_plant: Any = None) -> None:
        self.plant = plant
        self._make_plant = make_plant
        self.sample_period_s = plant.params.sample_period_s
        self.core = ControllerCore(self.sample_period_s)

    def move_to_rest(self, x_m: float, cold: bool = False) -> None:
        self.plant.reset(x_m, keep_warmth=not cold)

    def position_m(self) -> float:
        return self.plant.sample().laser_m

    def set_friction(self, condition: str) -> None:
        if self._make_plant is None:
            raise ValueError("this stage cannot change its friction condition")
        x = self.plant.sample().x_m
        self.plant = self._make_plant(condition)
        self.plant.reset(x)

    def observe(self, kind: str, params: dict, record: RunRecord, result: dict) -> None:
        return None

    def run(self, setup: ControlSetup, reference_m: np.ndarray) -> RunRecord:
        from .runs import Run, RunSpec, change_points

        ref = np.asarray(reference_m, dtype=float)
        if ref.ndim != 1 or ref.size == 0 or not np.all(np.isfinite(ref)):
            raise ValueError("reference must be a non-empty 1-D array of finite positions")
        spec = RunSpec("in-process", setup, *change_points(ref), ref.size).validate()
        plant, core = self.plant, self.core
        core.configure(**setup.kwargs())
        core.reset(plant.sample().laser_m)
        run = Run(spec, plant.index)
        while not run.done:
            s = plant.sample()
            r = run.reference()
            u = core.step(s.laser_m, r)
            run.record(s.laser_m, r, u, s.current_a, s.saturated, core.state().frozen, s.fault)
            plant.step(u)
        return run.to_record(self.sample_period_s)


def samples(duration_s: float, sample_period_s: float) -> int:
    """Number of samples in a duration, refusing non-finite or non-positive durations."""
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f"duration {duration_s!r} s must be a positive finite number")
    return max(1, round(duration_s / sample_period_s))
