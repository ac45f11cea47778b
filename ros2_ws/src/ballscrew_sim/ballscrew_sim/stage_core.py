"""The stage behind the simulator node, without ROS: the plant of the parameters in
force, the sample index and reset count the messages carry, and the drive that trips
when the plant fails numerically.

The node owns the topics, the services and the time modes (ballscrew_sim.drive) and
asks this for what each sample and each service does to the stage; tests drive it
directly. Invariants: the sample index never goes backwards (a reset moves the table,
not the clock: the next sample gets a fresh index and a new reset count), and parameter
changes reach the plant at the next reset.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Mapping

from nctf_common import cdr

from .params import StageParams, condition_warms_up, flat_params, friction_condition, from_flat
from .plant import FAULT_NUMERICAL, BallscrewPlant, StageSample

STAGE_PARAM_NAMES = frozenset(flat_params(StageParams()))
"""The stage parameters' names (dotted, SI: ballscrew_sim.params.flat_params)."""

REBUILDS_PLANT = frozenset({"seed", "warm_up_energy_j", "friction_condition"})
"""The simulator's own parameters that, like every stage parameter, need a new plant at
the next reset."""

StateValues = tuple[float, int, float, bool, bool, str]
"""stage/state's (laser m, encoder counts, current A, saturated, fault, fault name)."""


def trial_plant(params: StageParams) -> None:
    """Raise ValueError if a plant with these (valid, but maybe extreme) parameters cannot
    run: build it, read and step it once at mid travel. Found by fuzzing: e.g. a laser
    resolution of 5e-324 m overflows the count."""
    try:
        plant = BallscrewPlant(params, seed=0)
        plant.reset(0.5 * (params.travel_min_m + params.travel_max_m))
        plant.sample()
        plant.step(0.0)
        x = plant.sample()
        # and its messages can be written for a long run (10^9 samples: 2.3 days at 5 kHz)
        sec, nsec = cdr.sec_nsec(1e9 * params.sample_period_s)
        cdr.stage_state(sec, nsec, 10**9, x.laser_m, x.encoder_count, x.current_a,
                        x.saturated, False, "")
    except (ArithmeticError, ValueError, struct.error) as exc:
        raise ValueError(f"these stage parameters give a plant that cannot run: "
                         f"{exc or repr(exc)}") from exc


class StageCore:
    """See the module docstring. `stage_values()` gives the stage parameters in force
    (flat, SI: ballscrew_sim.params.flat_params), read whenever a plant is built."""

    def __init__(self, stage_values: Callable[[], Mapping[str, float]], *, seed: int,
                 warm_up_energy_j: float, condition: str, initial_position_m: float) -> None:
        self._stage_values = stage_values
        self.seed = seed
        self.warm_up_energy_j = warm_up_energy_j
        self.condition = condition
        self.friction_values: tuple[float, float] | None = None
        """set_friction's explicit (Tfmax N m, Csd N m s/rad) over the condition."""
        self.k = 0
        """The global sample index: never goes backwards."""
        self.resets = 0
        """StageState.reset_count: resets (and friction changes) served."""
        self.failed = ""
        """Why the plant failed (the drive is off), until a reset."""
        self.params_dirty = False
        """Parameters changed since the plant was built: a new plant at the next reset."""
        self._last_reading: tuple[float, int] = (0.0, 0)  # laser (m), encoder (counts)
        self.plant = self.build_plant()
        self.plant.reset(initial_position_m)

    # -- the plant ------------------------------------------------------------------
    def friction_params(self, condition: str, values: tuple[float, float] | None
                        ) -> StageParams:
        """The stage parameters in force with a friction condition and, if given, explicit
        (Tfmax N m, Csd N m s/rad) values over it; validated (ValueError)."""
        params = friction_condition(from_flat(dict(self._stage_values())), condition)
        if values is not None:
            params = from_flat({**flat_params(params), "friction.coulomb_nm": values[0],
                                "viscous_nms_per_rad": values[1]})
        return params

    def build_plant(self) -> BallscrewPlant:
        """A plant of the parameters in force, the seed and the friction condition; it
        warms up (warm_up_energy_j) only in the cold condition without explicit values."""
        warms = condition_warms_up(self.condition) and self.friction_values is None
        return BallscrewPlant(self.friction_params(self.condition, self.friction_values),
                              seed=int(self.seed),
                              warm_up_energy_j=float(self.warm_up_energy_j) if warms else 0.0)

    # -- samples --------------------------------------------------------------------
    def sample(self) -> tuple[StageSample | None, StateValues]:
        """This sample's plant state (None after a failure: it has none left to give) and
        stage/state's values. After a failure the sensors' last readings are sent with
        0 A and the fault `numerical`."""
        if self.failed:
            laser_m, enc = self._last_reading
            return None, (laser_m, enc, 0.0, False, True, FAULT_NUMERICAL)
        s = self.plant.sample()
        enc = min(max(s.encoder_count, -2**63), 2**63 - 1)  # int64, whatever the plant
        self._last_reading = (s.laser_m, enc)
        return s, (s.laser_m, enc, s.current_a, s.saturated, bool(s.fault), s.fault)

    def truth(self, s: StageSample) -> tuple[float, ...]:
        """stage/truth's values of a sample, SI."""
        p = self.plant.params
        r = p.screw_ratio_m_per_rad
        return (s.x_m, s.v_m_s, s.theta_rad, s.omega_rad_s, r * s.theta_rad,
                r * s.omega_rad_s, s.friction_nm, p.viscous_nms_per_rad * s.omega_rad_s,
                s.nut_force_n, float(self.plant.z))

    def advance(self, current_a: float) -> str:
        """Step the plant one sample with current_a and move to the next index. A plant
        that fails numerically (extreme parameters the trial let through) trips the
        drive, as a real one would: 0 A from then on, the samples going on with the last
        readings and the fault `numerical`, until a reset. Returns the failure's message
        when it happens at this step (the sample is then sent with the fault), else
        ""."""
        if self.failed:
            self.k += 1
            return ""
        try:
            self.plant.step(current_a)
            self.k += 1
            self.plant.sample()  # the reading can fail too (a laser count that overflows)
        except (ArithmeticError, ValueError) as exc:
            self.failed = (f"the plant failed at sample {self.k}: {exc or repr(exc)}; "
                           "the drive is off (fault numerical) until stage/reset")
            return self.failed
        return ""

    # -- services -------------------------------------------------------------------
    def reset(self, position_m: float, reset_friction_state: bool) -> None:
        """Put the table at rest at position_m (ValueError: refused, nothing changed),
        on a new plant if parameters changed; the friction's warmth is kept unless
        reset_friction_state."""
        if self.params_dirty:
            new = self.build_plant()
            if not reset_friction_state:  # the stage stays as warm as it was
                new.friction_energy_j = self.plant.friction_energy_j
            new.reset(position_m, keep_warmth=True)
            new.sample()
            self.plant, self.params_dirty = new, False
        else:
            self.plant.reset(position_m, keep_warmth=not reset_friction_state)
            self.plant.sample()
        self._after_reset()

    def set_friction(self, condition: str, values: tuple[float, float] | None
                     ) -> StageParams:
        """A new plant in the friction condition (and explicit values, if given), the
        table at rest where it was (within the travel); its parameters. ValueError:
        refused, nothing changed."""
        params = self.friction_params(condition, values)
        trial_plant(params)
        x = self.plant.sample().x_m
        self.condition, self.friction_values = condition, values
        self.plant = self.build_plant()
        self.params_dirty = False  # the new plant has the current parameters
        self.plant.reset(min(max(x, params.travel_min_m), params.travel_max_m))
        self._after_reset()
        return params

    def parameters_changed(self, condition: str | None = None) -> None:
        """Stage parameters, the seed, the warm-up or (given) the friction condition
        changed: they take effect on a new plant at the next reset."""
        if condition is not None:
            self.condition, self.friction_values = condition, None
        self.params_dirty = True

    def node_parameters_set(self, changes: Mapping[str, object]) -> None:
        """The simulator's parameters `changes` (name -> value, checked) were set: the
        seed, the warm-up and the friction condition among them, and any stage
        parameter, take effect on a new plant at the next reset."""
        if "seed" in changes:
            self.seed = int(changes["seed"])
        if "warm_up_energy_j" in changes:
            self.warm_up_energy_j = float(changes["warm_up_energy_j"])
        if REBUILDS_PLANT & changes.keys() or STAGE_PARAM_NAMES & changes.keys():
            condition = changes.get("friction_condition")
            self.parameters_changed(None if condition is None else str(condition))

    def _after_reset(self) -> None:
        """The table was put at rest (a reset, or a friction change that rebuilds the
        plant): the next sample gets a fresh index and a new reset count, which is how
        the controller tells a reset from samples it missed."""
        self.k += 1
        self.resets += 1
        self.failed = ""
