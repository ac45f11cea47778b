"""Per-sample controller core shared by the ROS controller node and offline runs.

One ``ControllerCore`` is stepped once per sample by whoever owns the loop (the ROS
node's timer, or an in-process simulation), so ROS and offline runs compute the same
currents from the same measurements. No ROS import here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from .compensator import NctfCompensator
from .nct import Nct
from .pid import Pid
from .velocity import BackwardDifference

__all__ = [
    "IDLE",
    "MODES",
    "Mode",
    "NCTF",
    "OPEN_LOOP",
    "PID",
    "P_NCTF",
    "ControllerCore",
    "ControllerState",
]

class Mode(StrEnum):
    """The controller's modes: the `mode` of controller/set_mode, controller/start_run and
    controller/state (a str, so the names on the wire compare equal)."""

    IDLE = "idle"
    """0 A, nothing integrates."""
    OPEN_LOOP = "open_loop"
    """A constant current for a duration, then 0 A (the open-loop experiment)."""
    P_NCTF = "p_nctf"
    """NCTF with KI = 0 (the ultimate-gain search)."""
    NCTF = "nctf"
    """PI NCTF, with the Eq. (6) antiwindup when asked."""
    PID = "pid"
    """A control_toolbox-style PID on the position error (comparison only)."""


IDLE, OPEN_LOOP, P_NCTF, NCTF, PID = Mode
MODES = tuple(m.value for m in Mode)


@dataclass(slots=True)
class ControllerState:
    """Snapshot of the last sample (for the controller-state message).

    A new object per ``ControllerCore.state`` call (not frozen: a frozen dataclass costs
    1.9 us to build against 0.25 us, and the lead's stage reads it every sample).

    e (m), e_rate (m/s), nct_rate (m/s), up (m/s; in "pid" mode: the PID error, m),
    uo (A; proportional part, in "pid" mode p and d parts), ui (A; integral part used
    in u), u (A; the command), frozen (integrator frozen by Eq. (6)).
    """

    mode: str
    e: float
    e_rate: float
    nct_rate: float
    up: float
    uo: float
    ui: float
    u: float
    frozen: bool


def _finite(name: str, value: Any, *, nonnegative: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if nonnegative and value < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return value


class ControllerCore:
    """The controller of the stage, one ``step`` per sample.

    Modes: ``"idle"`` (u = 0), ``"open_loop"`` (constant ``current_a`` for
    ``round(duration_s / T)`` samples from the ``configure`` call, then 0),
    ``"p_nctf"`` (NCTF with KI = 0), ``"nctf"`` (PI NCTF, Eq. (6) antiwindup if asked)
    and ``"pid"`` (control_toolbox-style PID on e and e_rate). The output is always
    clipped to +-u_max, the amplifier limit.

    Each ``step``: velocity by backward difference of the measurement; ``e = x_ref -
    x_meas``; ``e_rate = -v``. The reference is treated as piecewise constant (point-to-
    point positioning): its own derivative is ignored, so a reference step gives no
    derivative kick, as in the paper's constant-reference NCTF loop.

    Parameters
    ----------
    T : float
        Sampling period (s), > 0.
    u_max : float
        Amplifier current limit (A), > 0; 6 A for the paper's stage.
    """

    def __init__(self, T: float, u_max: float = 6.0) -> None:
        T = _finite("T", T)
        u_max = _finite("u_max", u_max)
        if T <= 0.0 or u_max <= 0.0:
            raise ValueError(f"T and u_max must be > 0, got T={T!r}, u_max={u_max!r}")
        self.T = T
        self.u_max = u_max
        self._vel = BackwardDifference(T)
        self._mode = IDLE
        self._comp: NctfCompensator | None = None
        self._pid: Pid | None = None
        self._current = 0.0
        self._n_open = 0
        self._k_open = 0
        self._clear_last()

    @property
    def mode(self) -> str:
        """The active mode."""
        return self._mode

    def _clear_last(self) -> None:
        self._e = self._e_rate = self._u = 0.0

    def configure(
        self,
        mode: Mode | str,
        *,
        nct: Nct | None = None,
        kp: float = 0.0,
        ki: float = 0.0,
        antiwindup: bool = True,
        current_a: float = 0.0,
        duration_s: float = math.inf,
        pid_params: dict[str, Any] | None = None,
    ) -> None:
        """Switch mode. Everything is validated first; on ValueError nothing changes.

        Arguments a mode does not use are still validated, then ignored. kp (A s/m) and
        ki (A/m) are the NCTF gains; ``"p_nctf"`` refuses ki != 0. ``pid_params`` are
        ``Pid`` keyword arguments; u_clamp_max/min default to +-u_max and may not exceed
        it. The velocity estimator is kept; the new compensator starts from zero.
        """
        if mode not in MODES:
            raise ValueError(f"unknown mode {mode!r}; valid: {', '.join(MODES)}")
        mode = Mode(mode)
        kp = _finite("kp", kp, nonnegative=True)
        ki = _finite("ki", ki, nonnegative=True)
        current_a = _finite("current_a", current_a)
        if abs(current_a) > self.u_max:
            raise ValueError(f"|current_a| = {abs(current_a)!r} A exceeds u_max {self.u_max!r} A")
        try:
            duration_s = float(duration_s)
        except (TypeError, ValueError):
            raise ValueError(f"duration_s must be a number, got {duration_s!r}") from None
        if math.isnan(duration_s) or duration_s < 0.0:
            raise ValueError(f"duration_s must be >= 0 (inf allowed), got {duration_s!r}")
        if not isinstance(antiwindup, bool):
            raise ValueError(f"antiwindup must be a bool, got {antiwindup!r}")
        if nct is not None and not isinstance(nct, Nct):
            raise ValueError(f"nct must be an Nct, got {type(nct).__name__}")
        comp = pid = None
        if mode in (P_NCTF, NCTF):
            if nct is None:
                raise ValueError(f"mode {mode!r} needs an NCT")
            if mode == P_NCTF and ki != 0.0:
                raise ValueError("mode 'p_nctf' is proportional only: ki must be 0")
            comp = NctfCompensator(
                nct, kp, ki if mode == NCTF else 0.0, self.T, self.u_max, antiwindup
            )
        elif mode == PID:
            params = {"u_clamp_max": self.u_max, "u_clamp_min": -self.u_max}
            params.update(pid_params or {})
            for key in ("u_clamp_max", "u_clamp_min"):
                if abs(_finite(key, params[key])) > self.u_max:
                    raise ValueError(f"{key} must lie within +-u_max = {self.u_max!r} A")
            try:
                pid = Pid(**params)
            except TypeError as exc:
                raise ValueError(f"bad pid_params: {exc}") from None
        elif pid_params:
            Pid(**pid_params)  # validated even if unused
        self._mode = mode
        self._comp = comp
        self._pid = pid
        self._current = current_a
        self._n_open = -1 if math.isinf(duration_s) else int(round(duration_s / self.T))
        self._k_open = 0
        self._clear_last()

    def reset(self, x_meas_m: float) -> None:
        """Restart the present mode at measured position ``x_meas_m`` (m).

        The velocity estimator takes ``x_meas_m`` as its previous sample (no spurious
        velocity on the first step), the compensator's integral is zeroed and the
        open-loop sample count restarts.
        """
        self._vel.reset(_finite("x_meas_m", x_meas_m))
        if self._comp is not None:
            self._comp.reset()
        if self._pid is not None:
            self._pid.reset()
        self._k_open = 0
        self._clear_last()

    def step(self, x_meas_m: float, x_ref_m: float, periods: int = 1) -> float:
        """One sample: measured and reference position (m) in, current (A) out.

        ``periods``: sample periods since the last step, 1 unless samples were missed
        (a realtime controller that fell behind); velocity, integral and the open-loop
        duration then count the time that passed. Raises ValueError for a non-finite
        measurement or reference, or periods < 1 (state unchanged).
        """
        if not (math.isfinite(x_meas_m) and math.isfinite(x_ref_m)):
            raise ValueError(f"non-finite input: x_meas={x_meas_m!r}, x_ref={x_ref_m!r}")
        if periods < 1:
            raise ValueError(f"periods must be >= 1, got {periods!r}")
        e_rate = -self._vel.update(x_meas_m, periods)
        e = x_ref_m - x_meas_m
        mode = self._mode
        if mode in (NCTF, P_NCTF):
            u = self._comp.update(e, e_rate, periods)
        elif mode == OPEN_LOOP:
            k = self._k_open
            if self._n_open < 0 or k < self._n_open:
                u = self._current
                self._k_open = k + periods
            else:
                u = 0.0
        elif mode == PID:
            u = self._pid.compute_command(e, e_rate, self.T * periods)
            u_max = self.u_max
            u = u_max if u > u_max else (-u_max if u < -u_max else u)
        else:
            u = 0.0
        self._e = e
        self._e_rate = e_rate
        self._u = u
        return u

    def state(self) -> ControllerState:
        """Values of the last ``step`` (zeros before the first one)."""
        mode = self._mode
        c = self._comp
        if c is not None:
            return ControllerState(
                mode, self._e, self._e_rate, c.nct_rate, c.up, c.uo, c.ui, self._u, c.frozen
            )
        p = self._pid
        if p is not None:
            uo = p.cmd_unsat - p.i_term_used
            return ControllerState(
                mode, self._e, self._e_rate, 0.0, p.p_error, uo, p.i_term_used, self._u, False
            )
        return ControllerState(mode, self._e, self._e_rate, 0.0, 0.0, 0.0, 0.0, self._u, False)
