"""The friction-free linear object of paper Section 6, Case 1 (Fig. 17).

X/U = K alpha_c / (s (s + alpha_obj)): the controller's macro model with the same
high-frequency gain K alpha_c and a different damping alpha_obj (alpha_obj = 0.001 1/s is
about a pure inertia). Same drive interface, delay, travel limits and laser as the
ballscrew plant, so every experiment runs on it unchanged.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .dynamics import zoh
from .params import StageParams
from .plant import FAULT_END_STOP_HIGH, FAULT_END_STOP_LOW, FAULT_NONE, StageSample
from .sensors import Encoder, Laser


class LinearObjectPlant:
    """Double integrator with damping alpha_obj, exactly discretised (ZOH)."""

    def __init__(
        self,
        alpha_obj: float,
        K_m_per_as: float = 32.3e-3,
        alpha_c: float = 505.0,
        params: StageParams | None = None,
        seed: int = 0,
        x0_m: float = 10e-3,
    ) -> None:
        if not (math.isfinite(alpha_obj) and alpha_obj >= 0.0):
            raise ValueError(f"alpha_obj {alpha_obj!r} 1/s must be finite and >= 0")
        self.params = params or StageParams()
        self.alpha_obj, self.K, self.alpha_c = alpha_obj, K_m_per_as, alpha_c
        self.seed = seed
        A = np.array([[0.0, 1.0], [0.0, -alpha_obj]])
        B = np.array([0.0, K_m_per_as * alpha_c])
        self._ad, self._bd = zoh(A, B, self.params.sample_period_s)
        self.reset(x0_m)

    def reset(self, x0_m: float | None = None, *, keep_warmth: bool = False) -> None:
        p = self.params
        x0 = float(self.state[0]) if x0_m is None else x0_m
        if not (math.isfinite(x0) and p.travel_min_m <= x0 <= p.travel_max_m):
            raise ValueError(f"reset position {x0_m!r} m is outside the travel range")
        self.state = np.array([x0, 0.0])
        self.index = 0
        self.fault = FAULT_NONE
        self._current = 0.0
        self._saturated = False
        self._pending = deque([0.0] * p.delay_samples)
        self._laser = Laser(p.laser_resolution_m, p.laser_noise_std_m, self.seed)
        self._encoder = Encoder(p.encoder_counts_per_rev)
        self._sample: StageSample | None = None

    def sample(self) -> StageSample:
        if self._sample is None or self._sample.index != self.index:
            x, v = self.state.tolist()
            laser_m, count = self._laser.read(x)
            r = self.params.screw_ratio_m_per_rad
            self._sample = StageSample(
                self.index, self.index * self.params.sample_period_s, laser_m, count,
                self._encoder.read(x / r), self._current, self._saturated, self.fault,
                x / r, v / r, x, v, 0.0, 0.0,
            )
        return self._sample

    def step(self, current_cmd_a: float) -> None:
        if not math.isfinite(current_cmd_a):
            raise ValueError(f"current command {current_cmd_a!r} A is not a finite number")
        p = self.params
        self._pending.append(float(current_cmd_a))
        cmd = self._pending.popleft()
        self.index += 1
        if self.fault:
            self._current, self._saturated = 0.0, False
            return
        i = min(max(cmd, -p.current_limit_a), p.current_limit_a)
        self._current, self._saturated = i, i != cmd or abs(i) >= p.current_limit_a
        self.state = self._ad @ self.state + self._bd * i
        x = float(self.state[0])
        if not p.travel_min_m <= x <= p.travel_max_m:
            self.fault = FAULT_END_STOP_LOW if x < p.travel_min_m else FAULT_END_STOP_HIGH
            self.state[:] = (min(max(x, p.travel_min_m), p.travel_max_m), 0.0)
