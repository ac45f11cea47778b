"""The Stage of the offline core: a plant and a ControllerCore stepped together in this
process (the paper scripts, the sweeps, the tests); the graph's is ros_stage.RosStage."""

from __future__ import annotations

from typing import Any

import numpy as np

from .control_law import ControllerCore
from .runs import Run, RunSpec, change_points
from .stage import ControlSetup, RunRecord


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
