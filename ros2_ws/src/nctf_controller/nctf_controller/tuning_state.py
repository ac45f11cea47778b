"""What the tuner's experiments leave for the next ones, without ROS.

The paper's procedure is a chain: the open-loop run gives the NCT (and alpha, K), the
ultimate-gain search KPu, the design the compensators; each later experiment asks for
what it needs here and is refused, naming the experiment to run first, when it is missing.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from . import experiments as ex
from .design import Compensator
from .procedure import ProcedureResults
from .stage import ControlSetup


@dataclass
class TunerState:
    """The last open-loop result, KPu (A s/m) and compensators, as the last experiment
    that made each of them left it."""

    open_loop: ex.OpenLoopResult | None = None
    kpu_a_s_per_m: float | None = None
    compensators: list[Compensator] = field(default_factory=list)

    def adopt(self, result: ProcedureResults) -> None:
        """A full tuning made all three afresh."""
        self.open_loop, self.kpu_a_s_per_m = result.open_loop, result.ultimate.kpu
        self.compensators = result.compensators

    def need_open_loop(self) -> ex.OpenLoopResult:
        if self.open_loop is None:
            raise ValueError("no NCT yet: run the open-loop experiment (or full tuning) first")
        return self.open_loop

    def need_kpu(self) -> float:
        if self.kpu_a_s_per_m is None:
            raise ValueError("no KPu: run find_ultimate_gain first")
        return self.kpu_a_s_per_m

    def compensator(self, name: str) -> Compensator:
        """The compensator called `name`; "" means the last designed (the one a full
        tuning applies)."""
        if not self.compensators:
            raise ValueError("no compensators yet: run design_compensators or full tuning")
        if not name:
            return self.compensators[-1]
        for c in self.compensators:
            if c.name == name:
                return c
        raise ValueError(f"unknown compensator {name!r}; have "
                         f"{', '.join(c.name for c in self.compensators)}")

    def nctf_setup(self, compensator: str, antiwindup: bool = True) -> ControlSetup:
        """PI NCTF with that compensator and the last NCT."""
        return ex.nctf_setup(self.compensator(compensator), self.need_open_loop().nct,
                             antiwindup)
