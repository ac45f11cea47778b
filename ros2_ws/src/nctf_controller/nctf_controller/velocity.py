"""Velocity estimate from the sampled laser position (backward difference)."""

from __future__ import annotations

import math

__all__ = ["BackwardDifference"]


class BackwardDifference:
    """Backward-difference velocity ``v_k = (x_k - x_{k-1}) / T``.

    The estimator consistent with the paper's 5 kHz controller, which computes the
    velocity from the interferometer position: it uses only the present and the last
    sample, so it adds no lag beyond half a sample (T/2 = 0.1 ms, against the 77 Hz
    screw/nut mode's 13 ms period) and no tuning parameter. The price is noise: with
    the 1.24 nm laser resolution the velocity is quantised in steps of
    ``1.24e-9 / T = 6.2 um/s`` at T = 0.2 ms (``quantisation_step``). The NCT and the
    linear stability analysis (``design.closed_loop_matrix``) assume this estimator.

    Parameters
    ----------
    T : float
        Sampling period (s), > 0.
    x0 : float, optional
        Initial position (m). Without it the first ``update`` returns 0 and only stores
        its sample.
    """

    __slots__ = ("T", "_inv_t", "_x_prev", "v")

    def __init__(self, T: float, x0: float | None = None) -> None:
        T = float(T)
        if not math.isfinite(T) or T <= 0.0:
            raise ValueError(f"T must be finite and > 0, got {T!r}")
        self.T = T
        self._inv_t = 1.0 / T
        self.v = 0.0
        self._x_prev: float | None = None if x0 is None else float(x0)

    def reset(self, x0: float) -> None:
        """Take ``x0`` (m) as the previous sample, so the next update sees no jump."""
        self._x_prev = float(x0)
        self.v = 0.0

    def update(self, x_m: float, periods: int = 1) -> float:
        """Return the velocity (m/s) after the new position sample ``x_m`` (m), taken
        ``periods`` sample periods after the last one (more than 1 when samples were
        missed: realtime)."""
        xp = self._x_prev
        self._x_prev = x_m
        self.v = 0.0 if xp is None else (x_m - xp) * self._inv_t / periods
        return self.v

    def quantisation_step(self, resolution_m: float = 1.24e-9) -> float:
        """Velocity step (m/s) of one count of a sensor with ``resolution_m`` (m)."""
        return float(resolution_m) * self._inv_t
