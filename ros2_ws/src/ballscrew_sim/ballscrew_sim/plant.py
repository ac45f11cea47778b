"""The emulated stage as one object: dynamics, amplifier, delay, travel limits, sensors.

Sample k is read with `sample()` (the measurement at t = k T); `step(current)` then
applies the command answering sample k (after the computation delay and the amplifier
limits) over [k T, (k+1) T] with a zero-order hold. Nothing here raises from deep inside
the integrator: leaving the travel range or a non-finite state becomes a reported fault
and the stage stops at the end stop.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from .dynamics import drive_sample, friction_vector, linear_matrices, zoh
from .params import WARM_UP_COULOMB_FACTOR, WARM_UP_VISCOUS_FACTOR, StageParams
from .sensors import Encoder, Laser

FAULT_NONE = ""
FAULT_END_STOP_LOW = "end_stop_low"
FAULT_END_STOP_HIGH = "end_stop_high"
FAULT_NUMERICAL = "numerical"

_WARMTH_STEP = 0.005  # re-derive friction and matrices when the warm-up state moved this much


@dataclass(slots=True)
class StageSample:
    """What the stage reports at sample k, and the ground truth behind it."""

    index: int
    time_s: float
    laser_m: float
    laser_count: int
    encoder_count: int
    current_a: float
    """Current applied over the interval that ended at this sample [A]."""
    saturated: bool
    """The amplifier was at a limit over that interval: the current at +/-6 A, or the
    command cut by the current or the voltage limit."""
    fault: str
    theta_rad: float
    omega_rad_s: float
    x_m: float
    v_m_s: float
    friction_nm: float
    """Mean LuGre friction torque over the last interval [N m]."""
    nut_force_n: float
    """Screw/nut force on the table at this sample [N]."""


class BallscrewPlant:
    """One emulated ballscrew stage (paper Fig. 2b) with its drive and sensors.

    Parameters
    ----------
    params
        Physical and sensor parameters (Table 1 plus documented choices).
    seed
        Seed of the laser noise, so runs are reproducible.
    x0_m
        Initial table position [m], at rest with relaxed nut spring and bristles.
    warm_up_energy_j
        Friction energy [J] that warms the stage by 1 - 1/e towards the warm condition
        (Coulomb x0.87, viscous x0.76); 0 keeps the friction fixed. 300 J makes the
        paper's 40 s, 20 mm, 0.6 Hz warm-up take the stage ~98% of the way.
    """

    def __init__(
        self,
        params: StageParams | None = None,
        seed: int = 0,
        x0_m: float = 10e-3,
        warm_up_energy_j: float = 300.0,
    ) -> None:
        self.cold_params = params or StageParams()
        self.seed = seed
        self.warm_up_energy_j = warm_up_energy_j
        self.reset(x0_m)

    # -- set-up ---------------------------------------------------------------------
    def reset(self, x0_m: float | None = None, *, keep_warmth: bool = False) -> None:
        """Put the table at rest at x0_m [m]; clear faults, delay line and sensors."""
        p = self.cold_params
        x0 = self.state[2] if x0_m is None and hasattr(self, "state") else x0_m
        if x0 is None or not (math.isfinite(x0) and p.travel_min_m <= x0 <= p.travel_max_m):
            raise ValueError(
                f"reset position {x0_m!r} m is outside the travel range "
                f"[{p.travel_min_m}, {p.travel_max_m}] m"
            )
        if not keep_warmth:
            self.friction_energy_j = 0.0
        r = p.screw_ratio_m_per_rad
        self.state = np.array([x0 / r, 0.0, x0, 0.0])
        self.z = 0.0
        self.index = 0
        self.fault = FAULT_NONE
        self.impact_speed_m_s = 0.0
        self._last_current = 0.0
        self._last_saturated = False
        self._last_friction = 0.0
        self._pending = deque([0.0] * p.delay_samples)
        self._laser = Laser(p.laser_resolution_m, p.laser_noise_std_m, self.seed)
        self._encoder = Encoder(p.encoder_counts_per_rev)
        self._sample: StageSample | None = None
        self._set_active_params()

    def _set_active_params(self) -> None:
        """Derive the friction of the current warm-up state and the discrete matrices."""
        cold = self.cold_params
        w = self.warmth
        p = replace(
            cold.with_friction(
                coulomb_nm=cold.friction.coulomb_nm * (1.0 - w * (1.0 - WARM_UP_COULOMB_FACTOR))
            ),
            viscous_nms_per_rad=cold.viscous_nms_per_rad
            * (1.0 - w * (1.0 - WARM_UP_VISCOUS_FACTOR)),
        )
        self.params = p
        A, B = linear_matrices(p)
        self._h = p.sample_period_s / p.substeps
        self._ad, self._bd = zoh(A, B, self._h)
        self._ad_half, self._bd_half = zoh(A, B, 0.5 * self._h)
        self._fr = friction_vector(p)
        self._amp = np.array([
            p.km_nm_per_a, p.current_limit_a, p.voltage_limit_v, p.back_emf_v_s_per_rad,
            p.winding_resistance_ohm, p.viscous_nms_per_rad, p.sample_period_s,
        ])
        self._warmth_applied = w

    @property
    def warmth(self) -> float:
        """Warm-up state in [0, 1]: 0 cold (Table 1), 1 fully warmed up."""
        if self.warm_up_energy_j <= 0.0:
            return 0.0
        return 1.0 - math.exp(-self.friction_energy_j / self.warm_up_energy_j)

    # -- per sample -----------------------------------------------------------------
    def sample(self) -> StageSample:
        """The measurement and ground truth at the current sample (cached per sample)."""
        if self._sample is None or self._sample.index != self.index:
            p = self.params
            th, w, x, v = self.state.tolist()
            laser_m, count = self._laser.read(x)
            r = p.screw_ratio_m_per_rad
            fn = p.nut_stiffness_n_per_m * (r * th - x) + p.nut_damping_ns_per_m * (r * w - v)
            self._sample = StageSample(
                index=self.index,
                time_s=self.index * p.sample_period_s,
                laser_m=laser_m,
                laser_count=count,
                encoder_count=self._encoder.read(th),
                current_a=self._last_current,
                saturated=self._last_saturated,
                fault=self.fault,
                theta_rad=th,
                omega_rad_s=w,
                x_m=x,
                v_m_s=v,
                friction_nm=self._last_friction,
                nut_force_n=fn,
            )
        return self._sample

    def step(self, current_cmd_a: float) -> None:
        """Apply the command answering this sample and integrate one sample period.

        The amplifier clips to +/-6 A and to the 45 V limit with back EMF (drive_sample).
        """
        if not math.isfinite(current_cmd_a):
            raise ValueError(f"current command {current_cmd_a!r} A is not a finite number")
        self._pending.append(float(current_cmd_a))
        cmd = self._pending.popleft()
        self.index += 1
        if self.fault:
            self._last_current, self._last_saturated, self._last_friction = 0.0, False, 0.0
            return
        p = self.params
        self.z, i, sat, tf, energy = drive_sample(
            self.state, self.z, cmd, self._amp, self._ad, self._bd,
            self._ad_half, self._bd_half, self._fr, p.substeps, self._h,
        )
        self._last_current, self._last_saturated, self._last_friction = i, sat, tf
        self._check_limits()
        if self.warm_up_energy_j > 0.0:
            self.friction_energy_j += energy
            if self.warmth - self._warmth_applied > _WARMTH_STEP:
                self._set_active_params()

    def run_open_loop(self, currents_a: np.ndarray) -> list[StageSample]:
        """Samples 0..n for a sequence of n current commands (convenience for tests)."""
        out = [self.sample()]
        for c in currents_a:
            self.step(float(c))
            out.append(self.sample())
        return out

    def _check_limits(self) -> None:
        p = self.params
        x = float(self.state[2])
        if (p.travel_min_m <= x <= p.travel_max_m and math.isfinite(self.z)
                and math.isfinite(self.state[0] + self.state[1] + self.state[3])):
            return
        if not (math.isfinite(x) and math.isfinite(self.z)) or not np.all(np.isfinite(self.state)):
            x_stop = min(max(x, p.travel_min_m), p.travel_max_m) if math.isfinite(x) else 0.0
            self._stop_at(FAULT_NUMERICAL, x_stop)
        elif x < p.travel_min_m:
            self._stop_at(FAULT_END_STOP_LOW, p.travel_min_m)
        else:
            self._stop_at(FAULT_END_STOP_HIGH, p.travel_max_m)

    def _stop_at(self, fault: str, x_m: float) -> None:
        """Latch a fault: the table sits at x_m, at rest, until reset()."""
        v = float(self.state[3])
        self.impact_speed_m_s = abs(v) if math.isfinite(v) else math.inf
        self.fault = fault
        self.state[:] = (x_m / self.params.screw_ratio_m_per_rad, 0.0, x_m, 0.0)
        self.z = 0.0
