"""NCTF compensator: NCT block plus PI with the conditionally-freeze antiwindup.

Maeda & Sato, Precision Engineering 32 (2008) 309-318, Fig. 3 / Fig. 12, Eq. (6).
"""

from __future__ import annotations

import math

from .nct import Nct

__all__ = ["NctfCompensator"]


class NctfCompensator:
    """NCTF control law for one sample: ``u = clip(KP up + ui, -u_max, u_max)``.

    ``up = e_rate - nct.rate(e)`` (the NCT block, Fig. 3), ``uo = KP up``, and the
    integral ``ui`` (A) follows the forward-Euler integrator ``ui += KI T up`` unless
    the conditionally-freeze rule of Eq. (6), with ``us = u_max``, freezes it::

        frozen  iff  antiwindup and |uo + ui| > u_max and up * ui >= 0

    (``up`` is the integrator's input, the "e" of Eq. (6)). KI = 0 gives P-only NCTF.

    Order within a sample: the output and the freeze test both use ``ui`` as it was
    before this sample's update, then ``ui`` is updated for the next sample. Reasons:
    the freeze test then judges the very command being sent (is *this* output
    saturated?), the step has no algebraic loop (a test on the updated ui would depend
    on its own outcome), and it is the forward-Euler form of d(ui)/dt = KI up that the
    linear analysis ``design.closed_loop_matrix`` uses.

    Parameters
    ----------
    nct : Nct
        The trajectory.
    kp : float
        Proportional gain (A s/m), >= 0.
    ki : float
        Integral gain (A/m), >= 0.
    T : float
        Sampling period (s), > 0.
    u_max : float
        Amplifier limit ``us`` (A), > 0; 6 A for the paper's stage.
    antiwindup : bool
        Apply Eq. (6); if False the integrator always integrates.

    Attributes
    ----------
    e, e_rate, nct_rate, up, uo, ui, u : float
        Values of the last ``update``: error (m), error rate (m/s), NCT rate at e (m/s),
        NCT output (m/s), proportional part (A), integral used in u (A), output (A).
    frozen : bool
        Whether the last ``update`` froze the integrator.
    """

    def __init__(
        self,
        nct: Nct,
        kp: float,
        ki: float,
        T: float,
        u_max: float = 6.0,
        antiwindup: bool = True,
    ) -> None:
        if not isinstance(nct, Nct):
            raise ValueError(f"nct must be an Nct, got {type(nct).__name__}")
        for name, value, low in (("kp", kp, 0.0), ("ki", ki, 0.0)):
            if not math.isfinite(value) or value < low:
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        for name, value in (("T", T), ("u_max", u_max)):
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        self.nct = nct
        self.kp = float(kp)
        self.ki = float(ki)
        self.T = float(T)
        self.u_max = float(u_max)
        self.antiwindup = bool(antiwindup)
        self._ki_t = self.ki * self.T
        self._rate = nct.rate
        self.reset()

    def reset(self) -> None:
        """Zero the integral and the last-step values."""
        self._ui = 0.0
        self.e = self.e_rate = self.nct_rate = self.up = self.uo = self.ui = self.u = 0.0
        self.frozen = False

    @property
    def integral(self) -> float:
        """Integrator state (A) that the next ``update`` will use."""
        return self._ui

    def update(self, e_m: float, e_rate_m_per_s: float, periods: int = 1) -> float:
        """One sample: error (m) and error rate (m/s) in, current (A) out. ``periods``
        sample periods since the last update (more than 1 after missed samples): the
        integral takes up over all of them, as held."""
        nct_rate = self._rate(e_m)
        up = e_rate_m_per_s - nct_rate
        uo = self.kp * up
        ui = self._ui
        v = uo + ui
        u_max = self.u_max
        frozen = self.antiwindup and (v > u_max or v < -u_max) and up * ui >= 0.0
        if not frozen:
            self._ui = ui + self._ki_t * up * periods
        u = u_max if v > u_max else (-u_max if v < -u_max else v)
        self.e = e_m
        self.e_rate = e_rate_m_per_s
        self.nct_rate = nct_rate
        self.up = up
        self.uo = uo
        self.ui = ui
        self.u = u
        self.frozen = frozen
        return u
