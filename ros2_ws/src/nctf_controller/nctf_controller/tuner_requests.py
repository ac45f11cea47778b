"""The tuner's service requests as checked arguments, without ROS.

A request field left at 0 (or empty) means "the default", as the .srv files say; the
defaults are the procedure's (ProcedureConfig, experiments) so that a service call and
the full tuning run the same experiment. Every value is checked against a range here and
refused with a ValueError naming the field; the tuner node turns that into the reply.
Requests are read by field name (any object with the .srv's fields will do).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

from . import experiments as ex
from .design import COMPENSATORS_OMEGA_N_T, MARGIN_OF_SAFETY
from .procedure import ProcedureConfig, step_duration_s

DEFAULTS = ProcedureConfig()
OMEGA_N_T_RANGE = (1e-4, 2.0)
CURRENT_RANGE_A = (-6.0, 6.0)


def finite(name: str, v: float, lo: float = -math.inf, hi: float = math.inf) -> float:
    """v as a float in [lo, hi], else ValueError naming the field."""
    v = float(v)
    if not math.isfinite(v) or not lo <= v <= hi:
        raise ValueError(f"{name} = {v!r} must be a finite number in [{lo}, {hi}]")
    return v


def or_default(v: float, default: float) -> float:
    """A request's 0 means the default."""
    return default if v == 0.0 else v


def given(req: Any, name: str, default: float, lo: float, hi: float) -> float:
    """Field `name` of the request, its 0 meaning `default`, checked to lie in [lo, hi]."""
    return finite(name, or_default(getattr(req, name), default), lo, hi)


def omega_n_ts(name: str, values: Any) -> list[float]:
    return [finite(name, w, *OMEGA_N_T_RANGE) for w in values]


@dataclass(frozen=True)
class Travel:
    """The tuner's travel limits and start position (its parameters), m."""

    min_m: float
    max_m: float
    start_m: float

    def check(self, name: str, x: float) -> float:
        """x if it lies within the travel, else ValueError naming it."""
        return finite(name, x, self.min_m, self.max_m)


@dataclass(frozen=True)
class OpenLoopArgs:
    current_a: float
    duration_s: float
    record_s: float

    @classmethod
    def of(cls, req: Any) -> OpenLoopArgs:
        tr = given(req, "duration_s", DEFAULTS.open_loop_duration_s, 1e-3, 5.0)
        return cls(given(req, "current_a", DEFAULTS.open_loop_current_a, *CURRENT_RANGE_A),
                   tr,
                   given(req, "record_s", DEFAULTS.open_loop_record_s, tr, 30.0))


@dataclass(frozen=True)
class TrialArgs:
    """The gain trials' step (m), duration (s) and oscillation threshold (m) of a
    find_ultimate_gain or check_stability_limit request."""

    step_m: float
    duration_s: float
    threshold_m: float

    @classmethod
    def of(cls, req: Any) -> TrialArgs:
        return cls(
            given(req, "step_m", ex.GAIN_TRIAL_STEP_M, 1e-9, 1e-3),
            given(req, "trial_duration_s", ex.GAIN_TRIAL_DURATION_S, 0.25, 10.0),
            given(req, "oscillation_threshold_m", ex.OSCILLATION_THRESHOLD_M, 1e-9, 1e-3))


def alpha_and_k(req: Any, ol: ex.OpenLoopResult | None) -> tuple[float, float]:
    """alpha (1/s) and K (m/(A s)) as the request gives them, 0 meaning the open-loop
    run's (`ol` may be None only when the request gives both)."""
    return (given(req, "alpha_per_s", ol and ol.alpha, 1.0, 1e5),
            given(req, "k_m_per_a_s", ol and ol.K, 1e-6, 10.0))


@dataclass(frozen=True)
class GainSearchArgs:
    """find_ultimate_gain: the KP bracket and tolerance in A s/m."""

    kp_min: float
    kp_max: float
    tolerance: float
    max_iterations: int
    trial: TrialArgs

    @classmethod
    def of(cls, req: Any) -> GainSearchArgs:
        lo = given(req, "kp_min_a_s_per_mm", ex.KP_START_A_S_PER_M / 1e3, 1e-3, 1e3)
        if not (math.isfinite(req.kp_max_a_s_per_mm) and req.kp_max_a_s_per_mm > lo):
            raise ValueError("kp_max_a_s_per_mm must be a finite upper bound above kp_min: "
                             "an ultimate-gain search needs one")
        hi = finite("kp_max_a_s_per_mm", req.kp_max_a_s_per_mm, lo, 1e3)
        tol = finite("tolerance_a_s_per_mm", req.tolerance_a_s_per_mm, 0.0, hi)
        return cls(lo * 1e3, hi * 1e3, tol * 1e3, int(req.max_iterations), TrialArgs.of(req))


@dataclass(frozen=True)
class DesignArgs:
    """design_compensators: KPu (A s/m, 0: the last search's), the designs' omega_n T,
    names and margin."""

    kpu: float
    omega_n_t: list[float]
    names: list[str]
    margin: float
    needs_open_loop: bool
    """alpha or K is not given, or the NCT is to be loaded: the last open-loop run's."""

    @classmethod
    def of(cls, req: Any, sample_period_s: float, last_kpu: float | None) -> DesignArgs:
        if req.sample_time_s and req.sample_time_s != sample_period_s:
            raise ValueError(f"sample_time_s {req.sample_time_s!r} s: the controller samples "
                             f"at {sample_period_s} s (0: that)")
        if req.kpu_a_s_per_mm < 0.0 or not math.isfinite(req.kpu_a_s_per_mm):
            raise ValueError(f"kpu_a_s_per_mm {req.kpu_a_s_per_mm!r} must be > 0 (0: the "
                             "last ultimate-gain search's)")
        kpu = or_default(req.kpu_a_s_per_mm, (last_kpu or 0.0) / 1e3) * 1e3
        if kpu <= 0.0:
            raise ValueError("no KPu: run find_ultimate_gain first or give kpu_a_s_per_mm")
        wts = omega_n_ts("omega_n_t", req.omega_n_t) or list(COMPENSATORS_OMEGA_N_T)
        names = list(req.names) or [chr(ord("A") + i) for i in range(len(wts))]
        margin = given(req, "margin", MARGIN_OF_SAFETY, 0.0, 0.99)
        return cls(kpu, wts, names, margin,
                   bool(req.load) or not (req.alpha_per_s and req.k_m_per_a_s))


@dataclass(frozen=True)
class StepArgs:
    """run_step: from the start position to the target, m and s."""

    start_m: float
    target_m: float
    duration_s: float
    band_m: float

    @classmethod
    def of(cls, req: Any, travel: Travel) -> StepArgs:
        start = travel.check("start_position_m", travel.start_m)  # from rest, reproducible
        if req.relative:
            target = travel.check("target (start + step_m)", start + finite("step_m", req.step_m))
        else:
            if req.target_m == 0.0:
                # what a request that set neither field reads ("{step_m: 1e-5}" without
                # relative), and the end stop itself
                raise ValueError("target_m 0 m is the travel's lower end: give target_m, or "
                                 "relative: true with step_m")
            target = travel.check("target_m", req.target_m)
        if target == start:
            raise ValueError("the step height is zero")
        dur = given(req, "duration_s", step_duration_s(target - start), 0.01, 120.0)
        band = given(req, "settle_band_m", DEFAULTS.band_m, 1e-10, 1e-3)
        return cls(start, target, dur, band)


@dataclass(frozen=True)
class StaircaseArgs:
    step_m: float
    n_steps: int
    dwell_s: float

    @classmethod
    def of(cls, req: Any, travel: Travel) -> StaircaseArgs:
        step = given(req, "step_m", DEFAULTS.staircase_step_m, 1e-10, 1e-3)
        n = int(given(req, "n_steps", DEFAULTS.staircase_steps, 1, 1000))
        dwell = given(req, "dwell_s", DEFAULTS.staircase_dwell_s, 0.01, 10.0)
        travel.check("staircase end", travel.start_m + n * step)
        return cls(step, n, dwell)


@dataclass(frozen=True)
class WarmUpArgs:
    amplitude_m: float
    frequency_hz: float
    duration_s: float
    curve_rate_hz: float
    """Rate of the curves in the reply (0: none)."""

    @classmethod
    def of(cls, req: Any) -> WarmUpArgs:
        return cls(
            given(req, "amplitude_m", ex.WARM_UP_AMPLITUDE_M, 0.0, 27e-3),
            given(req, "frequency_hz", ex.WARM_UP_FREQUENCY_HZ, 1e-3, 50.0),
            given(req, "duration_s", DEFAULTS.warm_up_duration_s, 0.01, 600.0),
            finite("curve_rate_hz", req.curve_rate_hz, 0.0, 5000.0))


def procedure_config(req: Any, travel: Travel) -> ProcedureConfig:
    """run_full_tuning: the procedure with what the request changes."""
    start = travel.check("start_position_m", travel.start_m)
    changes: dict[str, Any] = {
        "start_m": start, "stability_check": bool(req.check_stability_limit),
        "steps": bool(req.run_steps), "resolution": bool(req.run_resolution_test)}
    if req.open_loop_current_a:
        changes["open_loop_current_a"] = finite("open_loop_current_a",
                                                req.open_loop_current_a, *CURRENT_RANGE_A)
    if req.open_loop_duration_s:
        changes["open_loop_duration_s"] = finite("open_loop_duration_s",
                                                 req.open_loop_duration_s, 1e-3, 5.0)
    if req.ultimate_gain_step_m:
        changes["kpu_step_m"] = finite("ultimate_gain_step_m", req.ultimate_gain_step_m,
                                       1e-9, 1e-3)
    if len(req.omega_n_t):
        if len(req.omega_n_t) != 3:
            raise ValueError("omega_n_t must give three values (A, B, C)")
        changes["compensators_omega_n_T"] = tuple(omega_n_ts("omega_n_t", req.omega_n_t))
    if req.margin:
        changes["margin"] = finite("margin", req.margin, 0.0, 0.99)
    if len(req.stability_omega_n_t):
        changes["fig9_omega_n_T"] = tuple(omega_n_ts("stability_omega_n_t",
                                                     req.stability_omega_n_t))
    if req.warm_up_duration_s:
        changes["warm_up_duration_s"] = finite("warm_up_duration_s",
                                               req.warm_up_duration_s, 0.01, 600.0)
    if len(req.step_heights_m):
        changes["step_heights_m"] = tuple(
            finite("step height", h, 1e-9, 40e-3) for h in req.step_heights_m)
    for h in (*changes.get("step_heights_m", DEFAULTS.step_heights_m),
              DEFAULTS.antiwindup_step_m):
        travel.check("a step's target (start_position_m + height)", start + h)
    return replace(DEFAULTS, **changes)
