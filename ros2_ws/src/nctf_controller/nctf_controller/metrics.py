"""Step-response and staircase-resolution metrics (Section 5, Figs. 13-16).

Error convention as in the controller: error = target - position (m). Times in s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["StaircaseResult", "StepMetrics", "staircase_resolution", "step_metrics"]


@dataclass(frozen=True)
class StepMetrics:
    """Metrics of one step response (see ``step_metrics``).

    Attributes
    ----------
    step_m : float
        Step height target - x0 (m), signed.
    overshoot : float
        Largest travel past the target as a fraction of |step| (0 if none).
    overshoot_m : float
        The same in m.
    rise_time_s : float or None
        Time from 10 % to 90 % of the step (s), None if 90 % is never reached.
    settling_time_s : float or None
        Time from t[0] to the first sample from which |error| <= band holds to the end
        of the record (s); None if the last sample is outside the band.
    steady_state_error_m : float
        Mean error over the steady-state window (m).
    steady_state_std_m : float
        Standard deviation (ddof = 0) of the error over that window (m).
    steady_state_ptp_m : float
        Peak-to-peak of the error over that window (m).
    final_error_m : float
        Error at the last sample (m).
    steady_window_s : tuple of float
        (start, end) times of the steady-state window (s).
    reach_time_s : float or None
        Time from t[0] to the first sample with |error| <= band (s), whether or not it
        stays there (the paper's "time to reduce the error to less than 10 nm", Fig. 13);
        None if never.
    limit_after_arrival_s : float or None
        Time at the amplifier's limit (s) from the first sample at or past the target, or
        within the band, to the end of the record; None when no saturation record was
        given. The paper's Fig. 13: with the antiwindup "saturating only during the
        reaching phase", i.e. 0.
    """

    step_m: float
    overshoot: float
    overshoot_m: float
    rise_time_s: float | None
    settling_time_s: float | None
    steady_state_error_m: float
    steady_state_std_m: float
    steady_state_ptp_m: float
    final_error_m: float
    steady_window_s: tuple[float, float]
    reach_time_s: float | None = None
    limit_after_arrival_s: float | None = None


def _arrays(t, x) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float).ravel()
    x = np.asarray(x, dtype=float).ravel()
    if t.size != x.size or t.size < 2:
        raise ValueError("t and x must have equal lengths of at least 2 samples")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise ValueError("t and x must be finite")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("t must be strictly ascending")
    return t, x


def _crossing_time(t: np.ndarray, y: np.ndarray, level: float) -> float | None:
    """First time y reaches ``level`` (y starting below it), linearly interpolated."""
    idx = np.flatnonzero(y >= level)
    if idx.size == 0:
        return None
    k = int(idx[0])
    if k == 0:
        return float(t[0])
    y0, y1 = y[k - 1], y[k]
    return float(t[k - 1] + (level - y0) / (y1 - y0) * (t[k] - t[k - 1]))


def step_metrics(
    t: np.ndarray,
    x: np.ndarray,
    x0: float,
    target: float,
    band_m: float = 10e-9,
    steady_fraction: float = 0.1,
    saturated: np.ndarray | None = None,
) -> StepMetrics:
    """Metrics of a step from ``x0`` to ``target`` (m) whose reference steps at ``t[0]``.

    Parameters
    ----------
    t, x : array_like
        Time (s) and table position (m).
    x0, target : float
        Start position and step target (m); they must differ.
    band_m : float
        Half-width of the settling band (m); 10 nm as in Figs. 14-15.
    steady_fraction : float
        The steady-state window is the last ``steady_fraction`` of the record's
        duration: samples with ``t >= t[-1] - steady_fraction * (t[-1] - t[0])``.
    saturated : array_like of bool, optional
        Per sample, the amplifier was at its limit; gives ``limit_after_arrival_s``
        (each such sample counts one sample period, t[1] - t[0]).

    Returns
    -------
    StepMetrics
    """
    t, x = _arrays(t, x)
    x0, target, band_m = float(x0), float(target), float(band_m)
    h = target - x0
    if not (math.isfinite(h) and h != 0.0):
        raise ValueError("target and x0 must be finite and differ")
    if not (math.isfinite(band_m) and band_m > 0.0):
        raise ValueError(f"band_m must be finite and > 0, got {band_m!r}")
    if not 0.0 < steady_fraction <= 1.0:
        raise ValueError(f"steady_fraction must be in (0, 1], got {steady_fraction!r}")
    y = (x - x0) / h
    err = target - x
    over = max(0.0, float(np.max(y)) - 1.0)
    t10 = _crossing_time(t, y, 0.1)
    t90 = _crossing_time(t, y, 0.9)
    rise = None if t10 is None or t90 is None else t90 - t10
    outside = np.flatnonzero(np.abs(err) > band_m)
    if outside.size == 0:
        settle: float | None = 0.0
    elif outside[-1] == t.size - 1:
        settle = None
    else:
        settle = float(t[outside[-1] + 1] - t[0])
    inside = np.flatnonzero(np.abs(err) <= band_m)
    reach = float(t[inside[0]] - t[0]) if inside.size else None
    t_start = float(t[-1] - steady_fraction * (t[-1] - t[0]))
    w = err[t >= t_start]
    limit_after = None
    if saturated is not None:
        sat = np.asarray(saturated, dtype=bool).ravel()
        if sat.size != t.size:
            raise ValueError("saturated must have one entry per sample")
        arrived = np.flatnonzero(math.copysign(1.0, h) * err <= band_m)
        after = sat[arrived[0]:] if arrived.size else sat[:0]
        limit_after = float(np.count_nonzero(after) * (t[1] - t[0]))
    return StepMetrics(
        step_m=h,
        overshoot=over,
        overshoot_m=over * abs(h),
        rise_time_s=rise,
        settling_time_s=settle,
        steady_state_error_m=float(np.mean(w)),
        steady_state_std_m=float(np.std(w)),
        steady_state_ptp_m=float(np.ptp(w)),
        final_error_m=float(err[-1]),
        steady_window_s=(t_start, float(t[-1])),
        reach_time_s=reach,
        limit_after_arrival_s=limit_after,
    )


@dataclass(frozen=True)
class StaircaseResult:
    """Result of ``staircase_resolution``.

    Attributes
    ----------
    means_m, stds_m : tuple of float
        Mean and standard deviation (ddof = 0) of x over the second half of each dwell.
    resolved : tuple of bool
        For each level after the baseline one: is that step resolved?
    fraction_resolved : float
        Fraction of the steps that are resolved.
    smallest_resolved_step_m : float or None
        Smallest |commanded step| among the resolved ones, None if none is.
    """

    means_m: tuple[float, ...]
    stds_m: tuple[float, ...]
    resolved: tuple[bool, ...]
    fraction_resolved: float
    smallest_resolved_step_m: float | None


def staircase_resolution(
    t: np.ndarray,
    x: np.ndarray,
    step_times: Sequence[float],
    levels: Sequence[float],
    *,
    start_level: float | None = None,
    t_end: float | None = None,
) -> StaircaseResult:
    """Which steps of a stepwise reference are resolved (Fig. 16a, 5 nm steps).

    Dwell i runs from ``step_times[i]`` to ``step_times[i+1]`` (excluded; the last one to
    ``t_end`` included, default ``t[-1]``), with reference ``levels[i]``. If ``start_level`` is
    given, a first dwell from ``t[0]`` to ``step_times[0]`` at ``start_level`` is put in
    front (then ``step_times`` are the instants the reference steps to ``levels``, and
    every entry of ``levels`` is judged). Each dwell's second half gives a
    mean m_i and standard deviation s_i. Step i (i >= 1, commanded
    ``d_i = levels[i] - levels[i-1]``) is resolved iff

    - ``(m_i - m_{i-1}) * sign(d_i) > |d_i| / 2``: the plateau moved in the commanded
      direction by more than half the step, and
    - ``2 s_i < |d_i|``: the plateau's +-1 sigma band is narrower than the step, so
      neighbouring plateaus do not blur into each other.

    Parameters
    ----------
    t, x : array_like
        Time (s) and position (m).
    step_times : sequence of float
        Start time of each dwell (s), strictly ascending.
    levels : sequence of float
        Reference level of each dwell (m); consecutive levels must differ.
    start_level : float, optional
        Reference level (m) before ``step_times[0]``.
    t_end : float, optional
        End of the last dwell (s).

    Returns
    -------
    StaircaseResult
    """
    t, x = _arrays(t, x)
    st = [float(s) for s in step_times]
    lv = [float(v) for v in levels]
    if start_level is not None:
        st.insert(0, float(t[0]))
        lv.insert(0, float(start_level))
    if len(st) != len(lv) or len(st) < 2:
        raise ValueError("need equal numbers (>= 2) of step_times and levels")
    end = float(t[-1]) if t_end is None else float(t_end)
    bounds = [*st, end]
    if any(b1 <= b0 for b0, b1 in zip(bounds, bounds[1:], strict=False)):
        raise ValueError("step_times (and t_end) must be strictly ascending")
    means, stds = [], []
    last = len(bounds) - 2
    for i, (t0, t1) in enumerate(zip(bounds, bounds[1:], strict=False)):
        before_end = t <= t1 if i == last else t < t1  # the last dwell includes t_end
        sel = x[(t >= 0.5 * (t0 + t1)) & before_end]
        if sel.size < 2:
            raise ValueError(f"the dwell starting at {t0!r} s has < 2 samples in its second half")
        means.append(float(np.mean(sel)))
        stds.append(float(np.std(sel)))
    resolved = []
    for i in range(1, len(lv)):
        d = lv[i] - lv[i - 1]
        if d == 0.0:
            raise ValueError(f"levels {i - 1} and {i} are equal")
        moved = (means[i] - means[i - 1]) * math.copysign(1.0, d)
        resolved.append(bool(moved > 0.5 * abs(d) and 2.0 * stds[i] < abs(d)))
    steps = [abs(lv[i] - lv[i - 1]) for i in range(1, len(lv)) if resolved[i - 1]]
    return StaircaseResult(
        means_m=tuple(means),
        stds_m=tuple(stds),
        resolved=tuple(resolved),
        fraction_resolved=sum(resolved) / len(resolved),
        smallest_resolved_step_m=min(steps) if steps else None,
    )
