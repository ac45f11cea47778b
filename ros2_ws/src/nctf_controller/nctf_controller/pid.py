"""PID with the parameters and antiwindup semantics of ros-controls/control_toolbox.

Follows ``control_toolbox::Pid::compute_command(error, error_dot, dt)`` of
control_toolbox 6.3.0 (rolling branch, commit e274281, May 2026); the jazzy branch
(4.11.0, commit 05de3c6) has the same code for the three strategies kept here. Its
fourth, deprecated "legacy" strategy (removed in 5.7.0) is not reproduced: it has a
second flag with its own clamping rules, so it is not trivial.
"""

from __future__ import annotations

import math

__all__ = ["ANTIWINDUP_STRATEGIES", "Pid"]

ANTIWINDUP_STRATEGIES = ("none", "back_calculation", "conditional_integration")
_EPS = 2.220446049250313e-16  # std::numeric_limits<double>::epsilon()


class Pid:
    """PID controller mirroring control_toolbox's ``Pid``.

    Per call, with ``i_term`` as left by the previous call::

        cmd_unsat = p*error + i_term + d*error_dot
        cmd       = clamp(cmd_unsat, u_clamp_min, u_clamp_max)

    then, unless ``|error| <= error_deadband``, the integral is updated:

    - ``"none"``: ``i_term += dt * i * error``;
    - ``"back_calculation"`` (only if ``i != 0``):
      ``i_term += dt * (i * error + (cmd - cmd_unsat) / tracking_time_constant)``;
    - ``"conditional_integration"``: integrate as "none" except when the command is
      saturated (``|cmd_unsat - cmd| > eps``) and ``error * cmd_unsat > 0``.

    and finally ``i_term = clamp(i_term, i_clamp_min, i_clamp_max)`` for every strategy.
    Note the difference from the paper's Eq. (6): control_toolbox tests the sign of the
    error against the unsaturated command, Eq. (6) against the integral.

    As in control_toolbox, ``tracking_time_constant == 0`` with back-calculation takes a
    default: ``sqrt(d / i)`` if ``d != 0``, else ``p / i``. Unlike control_toolbox (which
    would divide by zero), a default that comes out as 0 (p = d = 0) is refused.

    Parameters
    ----------
    p, i, d : float
        Gains; with error in m and command in A: A/m, A/(m s), A s/m.
    i_clamp_max, i_clamp_min : float
        Bounds of the integral term (command units); ``i_clamp_min <= 0 <= i_clamp_max``.
    u_clamp_max, u_clamp_min : float
        Bounds of the command; ``u_clamp_min < u_clamp_max``.
    antiwindup_strategy : str
        One of ``ANTIWINDUP_STRATEGIES``.
    tracking_time_constant : float
        Back-calculation time constant (s), >= 0 (0 selects the default above).
    error_deadband : float
        No integration while ``|error| <= error_deadband`` (default: machine epsilon).

    Attributes
    ----------
    p_error, d_error, i_term, cmd, cmd_unsat : float
        Last error, error derivative, integral term after the update, command and
        unclamped command. ``i_term_used`` is the integral term that entered ``cmd``.
    """

    def __init__(
        self,
        p: float = 0.0,
        i: float = 0.0,
        d: float = 0.0,
        i_clamp_max: float = math.inf,
        i_clamp_min: float = -math.inf,
        u_clamp_max: float = math.inf,
        u_clamp_min: float = -math.inf,
        antiwindup_strategy: str = "none",
        tracking_time_constant: float = 0.0,
        error_deadband: float = _EPS,
    ) -> None:
        for name, value in (("p", p), ("i", i), ("d", d)):
            if not math.isfinite(value):
                raise ValueError(f"PID gain {name} must be finite, got {value!r}")
        if math.isnan(u_clamp_min) or math.isnan(u_clamp_max) or not u_clamp_min < u_clamp_max:
            raise ValueError(
                f"u_clamp_min ({u_clamp_min!r}) must be less than u_clamp_max ({u_clamp_max!r})"
            )
        if math.isnan(i_clamp_min) or i_clamp_min > 0.0:
            raise ValueError(f"i_clamp_min must be <= 0, got {i_clamp_min!r}")
        if math.isnan(i_clamp_max) or i_clamp_max < 0.0:
            raise ValueError(f"i_clamp_max must be >= 0, got {i_clamp_max!r}")
        if antiwindup_strategy not in ANTIWINDUP_STRATEGIES:
            raise ValueError(
                f"unknown antiwindup_strategy {antiwindup_strategy!r}; "
                f"valid: {', '.join(ANTIWINDUP_STRATEGIES)}"
            )
        if not math.isfinite(error_deadband) or error_deadband < 0.0:
            raise ValueError(f"error_deadband must be finite and >= 0, got {error_deadband!r}")
        trc = float(tracking_time_constant)
        if antiwindup_strategy == "back_calculation":
            if not math.isfinite(trc) or trc < 0.0:
                raise ValueError(
                    f"back_calculation requires a finite tracking_time_constant >= 0, got {trc!r}"
                )
            if abs(trc) <= _EPS and abs(i) > _EPS:
                trc = math.sqrt(d / i) if abs(d) > _EPS else p / i
                if not trc > 0.0:
                    raise ValueError(
                        "back_calculation: the default tracking_time_constant "
                        f"(sqrt(d/i) or p/i) is {trc!r}; give a positive one"
                    )
        self.p, self.i, self.d = float(p), float(i), float(d)
        self.i_clamp_max, self.i_clamp_min = float(i_clamp_max), float(i_clamp_min)
        self.u_clamp_max, self.u_clamp_min = float(u_clamp_max), float(u_clamp_min)
        self.antiwindup_strategy = antiwindup_strategy
        self.tracking_time_constant = trc
        self.error_deadband = float(error_deadband)
        self.reset()

    def reset(self, save_i_term: bool = False) -> None:
        """Clear errors and command; keep the integral term only if ``save_i_term``."""
        self.p_error = self.d_error = self.cmd = self.cmd_unsat = self.i_term_used = 0.0
        if not save_i_term:
            self.i_term = 0.0

    def compute_command(self, error: float, error_dot: float, dt: float) -> float:
        """Command for this sample. ``dt == 0`` returns the last command unchanged.

        Raises ValueError for ``dt < 0``; a non-finite error or error_dot gives NaN
        without touching the state (as control_toolbox).
        """
        if abs(dt) <= _EPS:
            return self.cmd
        if dt < 0.0:
            raise ValueError("Pid is called with negative dt")
        self.p_error = error
        self.d_error = error_dot
        if not (math.isfinite(error) and math.isfinite(error_dot)):
            self.cmd = math.nan
            return self.cmd
        i_term = self.i_term
        cmd_unsat = self.p * error + i_term + self.d * error_dot
        cmd = min(max(cmd_unsat, self.u_clamp_min), self.u_clamp_max)
        if abs(error) > self.error_deadband:
            strategy = self.antiwindup_strategy
            if strategy == "none":
                i_term += dt * self.i * error
            elif strategy == "back_calculation":
                if abs(self.i) > _EPS:
                    i_term += dt * (
                        self.i * error + (cmd - cmd_unsat) / self.tracking_time_constant
                    )
            elif not (abs(cmd_unsat - cmd) > _EPS and error * cmd_unsat > 0.0):
                i_term += dt * self.i * error
        self.i_term_used = self.i_term
        self.i_term = min(max(i_term, self.i_clamp_min), self.i_clamp_max)
        self.cmd_unsat = cmd_unsat
        self.cmd = cmd
        return cmd
