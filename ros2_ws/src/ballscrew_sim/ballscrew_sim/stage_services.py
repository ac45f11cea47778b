"""What the simulator's services do to the stage, without ROS: stage/reset,
stage/release, stage/run_until and stage/set_friction on a StageCore and its lockstep
hold, each answered with whether it was done, the message, and whether the node must
publish the waiting sample (lockstep: the controller answers only a sample it is sent).

The node calls these under its lock and fills the responses; the tests call them
directly.
"""

from __future__ import annotations

from typing import NamedTuple

from .drive import LockstepHold
from .params import StageParams
from .stage_core import StageCore


class Answer(NamedTuple):
    success: bool
    message: str
    publish: bool = False
    """Publish the sample the stage now waits at (lockstep, running)."""


class StageServices:
    """The four stage services on `core`; `lockstep` False: the wall clock runs the
    stage, nothing is held and nothing needs publishing."""

    def __init__(self, core: StageCore, lockstep: bool) -> None:
        self.core = core
        self.lockstep = lockstep
        self.hold = LockstepHold()

    def _running(self) -> bool:
        return self.lockstep and not self.hold.held

    def reset(self, position_m: float, reset_friction_state: bool, hold: bool) -> Answer:
        """The table at rest at position_m; held there if asked (lockstep)."""
        try:
            self.core.reset(position_m, reset_friction_state)
        except (ValueError, ArithmeticError) as exc:
            return Answer(False, f"reset refused: {exc or repr(exc)}")
        self.hold.reset(hold and self.lockstep)
        return Answer(True, f"stage at rest at {position_m * 1e3:.6f} mm, sample "
                            f"{self.core.k}", self._running())

    def release(self) -> Answer:
        """Run on without a target (refused while the plant has failed)."""
        if self.core.failed:
            return Answer(False, f"release refused: {self.core.failed}")
        if not self.hold.release():
            return Answer(True, "not held")
        return Answer(True, f"released at sample {self.core.k}", True)

    def run_until(self, until: int) -> Answer:
        """Run to sample `until` and hold there (lockstep only; refused while the plant
        has failed)."""
        k = self.core.k
        if not self.lockstep:
            return Answer(False, "stage/run_until refused: time_mode is realtime (the wall "
                                 "clock runs the stage); it needs lockstep")
        if self.core.failed:
            return Answer(False, f"run_until refused: {self.core.failed}")
        was_held = self.hold.run_until(until, k)
        if was_held is None:  # got there already: a repeat, or nothing to run
            return Answer(True, f"at sample {k}, not before {until}")
        return Answer(True, f"running from sample {k} to {until}", was_held)

    def set_friction(self, condition: str, values: tuple[float, float] | None
                     ) -> tuple[Answer, StageParams | None]:
        """A new plant in the friction condition (explicit Tfmax, Csd if given), the
        table at rest where it was; its parameters (None: refused, nothing changed)."""
        try:
            params = self.core.set_friction(condition, values)
        except (ValueError, ArithmeticError) as exc:
            return Answer(False, str(exc) or repr(exc)), None
        warm = ("; warms up as it runs" if self.core.plant.warm_up_energy_j > 0.0
                else "; held")
        return Answer(True, f"friction {condition}: Tfmax {params.friction.coulomb_nm} N m, "
                            f"Csd {params.viscous_nms_per_rad}{warm}", self._running()), params
