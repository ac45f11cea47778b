"""Physical parameters of the emulated stage (paper Table 1 plus our documented choices).

Everything is SI: m, rad, s, kg, N, N m, A, V. The paper's Table 1 values are the
defaults; what the paper leaves open (friction law, pre-sliding stiffness, winding
resistance, encoder resolution, sensor noise) is chosen here and justified in
docs/physics.md, calibrated so that the stage reproduces the paper's open-loop
response, its KPu and its sensor noise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

LEAD_M_PER_REV = 2e-3
"""Ballscrew lead (Table 1): 2 mm of table travel per screw revolution."""

SCREW_RATIO_M_PER_RAD = LEAD_M_PER_REV / (2.0 * math.pi)
"""r = lead / 2 pi: table metres per screw radian."""


MAX_TRAVEL_M = 1e3
"""Travel limits must lie within +/- this [m] (a kilometre: any stage, finite counts)."""
MIN_LASER_RESOLUTION_M = 1e-15
"""Smallest non-zero laser quantum [m] (a femtometre, far below any interferometer)."""


@dataclass(frozen=True)
class LuGreParams:
    """LuGre friction on the screw (Canudas de Wit et al., IEEE TAC 1995).

    dz/dt = w - sigma0 |w| z / g(w),  g(w) = Tc + (Ts - Tc) exp(-(w/ws)^2),
    T_fric = sigma0 z + sigma1 dz/dt   (viscous Csd w is kept in the linear part).

    In steady sliding T_fric = g(w) sign(w), i.e. Coulomb friction Tc = Tfmax of
    Table 1; at nanometre scale the bristle deflection z gives the spring-like,
    hysteretic pre-sliding behaviour.
    """

    coulomb_nm: float = 0.046
    """Tc, Coulomb friction torque = Tfmax of Table 1 [N m]."""
    static_ratio: float = 1.1
    """Ts / Tc, stiction over Coulomb; the calibration found it hardly matters."""
    stribeck_rad_s: float = 3.0
    """ws, Stribeck velocity on the screw [rad/s] (about 1 mm/s of table speed)."""
    sigma0_nm_per_rad: float = 10.0
    """sigma0, bristle (pre-sliding) stiffness [N m/rad]."""
    sigma1_nms_per_rad: float = 0.085
    """sigma1, bristle micro-damping [N m s/rad]; about critical damping of J on sigma0."""


@dataclass(frozen=True)
class StageParams:
    """The two-inertia ballscrew model of paper Fig. 2b with amplifier and sensors."""

    km_nm_per_a: float = 0.172
    """Km, motor torque constant [N m/A] (Table 1)."""
    table_mass_kg: float = 3.57
    """M, table mass [kg] (Table 1)."""
    inertia_kgm2: float = 1.81e-4
    """J, inertia of motor, coupling and screw [kg m^2] (Table 1)."""
    viscous_nms_per_rad: float = 0.00097
    """Csd, viscous friction on the screw [N m s/rad] (Table 1)."""
    nut_stiffness_n_per_m: float = 8.3e5
    """Kn, screw/nut spring [N/m] (Table 1)."""
    nut_damping_ns_per_m: float = 1700.0
    """Cn, screw/nut damper [N s/m] (Table 1)."""
    screw_ratio_m_per_rad: float = SCREW_RATIO_M_PER_RAD
    """r = lead / 2 pi [m/rad]; 2 mm lead (Table 1)."""
    friction: LuGreParams = field(default_factory=LuGreParams)
    """Nonlinear friction on the screw; None-like zero Tc gives a friction-free stage."""

    current_limit_a: float = 6.0
    """Amplifier current limit [A] (Table 1)."""
    voltage_limit_v: float = 45.0
    """Amplifier voltage limit [V] (Table 1)."""
    back_emf_v_s_per_rad: float = 0.086
    """Motor back EMF constant [V s/rad] (Table 1)."""
    winding_resistance_ohm: float = 2.0
    """Winding resistance [ohm]: our assumption (not in the paper), typical of a
    0.17 N m/A dc servo motor; the voltage limit then binds above ~3 A at full speed."""

    travel_min_m: float = 0.0
    travel_max_m: float = 55e-3
    """Travel range 0-55 mm (Table 1); leaving it is an end-stop fault."""

    sample_period_s: float = 2e-4
    """T, controller sampling period (5 kHz, Table 1)."""
    substeps: int = 30
    """Integration sub-steps per sample (dynamics.py). The scheme is second order: against
    a converged Radau reference a 0.3 s, 2 A open-loop run is off by 0.44/0.11/0.028 nm
    at 10/20/40 sub-steps; 30 keeps it near 0.05 nm."""
    delay_samples: int = 1
    """Computation delay: the command answering sample k is applied from k + delay."""

    laser_resolution_m: float = 1.24e-9
    """Laser interferometer quantisation (Table 1)."""
    laser_noise_std_m: float = 0.7e-9
    """Gaussian sensor noise before quantisation; gives ~5 nm peak-to-peak with the
    motor off over 0.2 s (paper Fig. 16b). Our calibration."""
    encoder_counts_per_rev: int = 10000
    """Motor encoder, 2500 lines x4: 0.2 um of table travel per count. Our assumption."""

    def validate(self) -> StageParams:
        """Return self, or raise ValueError naming the first parameter out of range."""
        for name, value in _flat(self).items():
            if not math.isfinite(value):
                raise ValueError(f"{name} = {value!r} is not a finite number")
            strict = name in _STRICTLY_POSITIVE
            if value < 0.0 or (value == 0.0 and strict):
                raise ValueError(f"{name} = {value!r} must be {'>' if strict else '>='} 0")
        if not self.travel_min_m < self.travel_max_m:
            raise ValueError("travel_min_m must be below travel_max_m")
        # Bounds that keep the laser count a finite number for every reading (found by
        # fuzzing: a noise std of 1e300 m passed the trial and a later draw overflowed),
        # far outside any real stage.
        if max(abs(self.travel_min_m), abs(self.travel_max_m)) > MAX_TRAVEL_M:
            raise ValueError(f"the travel range must lie within +/-{MAX_TRAVEL_M:g} m")
        if 0.0 < self.laser_resolution_m < MIN_LASER_RESOLUTION_M:
            raise ValueError(f"laser_resolution_m = {self.laser_resolution_m!r} must be 0 "
                             f"(unquantised) or >= {MIN_LASER_RESOLUTION_M:g} m")
        if self.laser_noise_std_m > self.travel_max_m - self.travel_min_m:
            raise ValueError(f"laser_noise_std_m = {self.laser_noise_std_m!r} m is wider "
                             "than the travel range: no position measurement")
        if not 1 <= self.substeps <= 10000:
            raise ValueError(f"substeps = {self.substeps} must be in 1..10000")
        if self.delay_samples not in (0, 1, 2):
            raise ValueError(f"delay_samples = {self.delay_samples} must be 0, 1 or 2")
        if self.friction.static_ratio < 1.0:
            raise ValueError("friction.static_ratio (Ts/Tc) must be >= 1")
        return self

    def with_friction(self, **changes: float) -> StageParams:
        """A copy with some LuGre parameters changed."""
        return replace(self, friction=replace(self.friction, **changes))

    def to_dict(self) -> dict:
        return asdict(self)


_STRICTLY_POSITIVE = {
    "km_nm_per_a", "table_mass_kg", "inertia_kgm2", "nut_stiffness_n_per_m",
    "screw_ratio_m_per_rad", "current_limit_a", "voltage_limit_v", "winding_resistance_ohm",
    "sample_period_s", "encoder_counts_per_rev", "friction.stribeck_rad_s",
}


def _flat(p: StageParams) -> dict[str, float]:
    """Every numeric parameter by its flat name ("friction.sigma0_nm_per_rad", ...)."""
    out = {k: v for k, v in asdict(p).items() if k != "friction"}
    out.update({f"friction.{k}": v for k, v in asdict(p.friction).items()})
    return out


def flat_params(p: StageParams) -> dict[str, float]:
    """Flat name -> value, the names the simulator node declares as ROS parameters."""
    return _flat(p)


def from_flat(values: dict[str, float]) -> StageParams:
    """StageParams from flat names (missing names keep Table 1 defaults); validated."""
    base = StageParams()
    top = {k: v for k, v in values.items() if not k.startswith("friction.")}
    fr = {k.removeprefix("friction."): v for k, v in values.items() if k.startswith("friction.")}
    for k in ("substeps", "delay_samples", "encoder_counts_per_rev"):
        if k in top:
            if float(top[k]) != int(top[k]):
                raise ValueError(f"{k} must be an integer")
            top[k] = int(top[k])
    unknown = set(top) - set(_flat(base)) | {f"friction.{k}" for k in fr} - set(_flat(base))
    if unknown:
        raise ValueError(f"unknown stage parameter(s): {sorted(unknown)}")
    return replace(base, friction=replace(base.friction, **fr), **top).validate()


WARM_UP_COULOMB_FACTOR = 0.87
"""Coulomb friction after warm-up relative to cold. The paper's copy reads "?3%" with a
digit lost; we take 13%, the smallest two-digit reading (documented in docs/physics.md)."""
WARM_UP_VISCOUS_FACTOR = 0.76
"""Viscous friction after warm-up relative to cold: lowered by 24% (paper Section 5)."""

SECTION6_TFMAX_NM = (0.0, 0.023, 0.046, 0.138)
"""Coulomb friction values of the paper's Section 6, Case 2 [N m]."""


def condition_warms_up(name: str) -> bool:
    """Whether a stage in friction condition `name` still warms up as it runs.

    Only "cold" does. "warm" is already where the warm-up ends, and a Section 6 object or
    explicit values are frictions the user chose: warming those by the cold stage's
    factors would take them past the paper's warm state or away from what was asked.
    """
    return name == "cold"


def friction_condition(base: StageParams, name: str) -> StageParams:
    """Stage parameters for a named friction condition.

    Names: "cold" (Table 1), "warm" (after the paper's 40 s warm-up), and
    "tfmax_<value>" for the Section 6 Case 2 objects (e.g. "tfmax_0.138"), which keep
    the cold viscous friction and change only Tc.
    """
    cold = base
    if name == "cold":
        return cold
    if name == "warm":
        return replace(
            cold.with_friction(coulomb_nm=cold.friction.coulomb_nm * WARM_UP_COULOMB_FACTOR),
            viscous_nms_per_rad=cold.viscous_nms_per_rad * WARM_UP_VISCOUS_FACTOR,
        )
    if name.startswith("tfmax_"):
        if "_" in name.removeprefix("tfmax_"):  # float() reads "0_138" as 138
            raise ValueError(f"friction condition {name!r}: write Tfmax with a decimal "
                             "point, e.g. 'tfmax_0.138'")
        try:
            tc = float(name.removeprefix("tfmax_"))
        except ValueError:
            raise ValueError(f"friction condition {name!r}: Tfmax is not a number") from None
        if not (math.isfinite(tc) and 0.0 <= tc <= 1.0):
            raise ValueError(f"friction condition {name!r}: Tfmax must be in [0, 1] N m")
        return cold.with_friction(coulomb_nm=tc)
    raise ValueError(
        f"unknown friction condition {name!r}; expected 'cold', 'warm' or 'tfmax_<N m>'"
    )
