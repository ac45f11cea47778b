"""Laser interferometer and motor encoder models, with seeded noise for reproducible runs."""

from __future__ import annotations

import math

import numpy as np

_NOISE_BLOCK = 4096  # noise drawn in blocks: one Generator call per 4096 samples


class Laser:
    """Table position as the laser reads it: true position plus Gaussian noise, quantised.

    Quantisation rounds to the nearest count of `resolution_m` (1.24 nm, Table 1); a
    resolution of 0 turns quantisation off (count is then 0), for integrator checks.
    """

    def __init__(self, resolution_m: float, noise_std_m: float, seed: int) -> None:
        self.resolution_m = resolution_m
        self.noise_std_m = noise_std_m
        self._rng = np.random.default_rng(seed)
        self._block = np.empty(0)
        self._i = 0

    def read(self, x_true_m: float) -> tuple[float, int]:
        """Return (position [m], count) for the true table position."""
        if self._i >= self._block.size:
            self._block = self._rng.standard_normal(_NOISE_BLOCK) * self.noise_std_m
            self._i = 0
        noisy = x_true_m + self._block[self._i]
        self._i += 1
        if self.resolution_m <= 0.0:
            return noisy, 0
        count = round(noisy / self.resolution_m)
        return count * self.resolution_m, count


class Encoder:
    """Incremental motor encoder: screw angle floored to whole counts."""

    def __init__(self, counts_per_rev: int) -> None:
        self.counts_per_rad = counts_per_rev / (2.0 * math.pi)

    def read(self, theta_rad: float) -> int:
        return math.floor(theta_rad * self.counts_per_rad)
