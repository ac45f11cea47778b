"""Nominal characteristic trajectory (NCT) and its construction from an open-loop run.

Maeda & Sato, Precision Engineering 32 (2008) 309-318, Section 3 (Figs. 3-5).
The NCT is a curve on the phase plane (e, de/dt), e = reference - position. Here it is
stored as the magnitude |de/dt| at ascending knots of |e|, and used odd-symmetrically:
``rate(e) = -sign(e) * interp(|e|)`` (the table moves towards the target, so the
error rate has the opposite sign of the error). SI units: m and m/s.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .design import k_from_open_loop

__all__ = ["Nct", "NctBuild", "build_nct", "isotonic_increasing"]


@dataclass(frozen=True, eq=False)
class Nct:
    """Piecewise-linear NCT, odd-symmetric about the origin.

    Attributes
    ----------
    e_knots : ndarray
        Error knots (m), strictly ascending, ``e_knots[0] == 0``.
    rate_knots : ndarray
        |de/dt| of the nominal trajectory at each knot (m/s), ``rate_knots[0] == 0``,
        nondecreasing.
    alpha : float
        Inclination of the straight part near the origin (1/s): the NCT is
        ``de/dt = -alpha e`` on the first segment, so ``rate_knots[1] == alpha*e_knots[1]``.

    Notes
    -----
    Beyond the last knot the NCT holds the last knot's rate (the measured maximum,
    Section 3.2). Arrays are copied and made read-only; the scalar path ``rate`` works
    on precomputed Python lists (bisect + slope), about 0.3 us per call in CPython.
    """

    e_knots: np.ndarray
    rate_knots: np.ndarray
    alpha: float
    _e: list = field(init=False, repr=False)
    _r: list = field(init=False, repr=False)
    _s: list = field(init=False, repr=False)

    def __post_init__(self) -> None:
        e = np.array(self.e_knots, dtype=float).ravel()
        r = np.array(self.rate_knots, dtype=float).ravel()
        alpha = float(self.alpha)
        if e.size < 2 or e.size != r.size:
            raise ValueError(
                f"need >= 2 knots and equal lengths, got {e.size} e_knots, {r.size} rate_knots"
            )
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(r))):
            raise ValueError("NCT knots must be finite")
        if e[0] != 0.0 or r[0] != 0.0:
            raise ValueError("the NCT must start at the origin: e_knots[0] == rate_knots[0] == 0")
        if np.any(np.diff(e) <= 0.0):
            raise ValueError("e_knots must be strictly ascending")
        if np.any(np.diff(r) < 0.0):
            raise ValueError("rate_knots must be nondecreasing")
        if not math.isfinite(alpha) or alpha <= 0.0:
            raise ValueError(f"alpha must be finite and > 0, got {alpha!r}")
        if not math.isclose(r[1], alpha * e[1], rel_tol=1e-9):
            raise ValueError(
                f"first segment slope {r[1] / e[1]!r} 1/s does not match alpha {alpha!r} 1/s"
            )
        e.setflags(write=False)
        r.setflags(write=False)
        el, rl = e.tolist(), r.tolist()
        slopes = [(rl[i + 1] - rl[i]) / (el[i + 1] - el[i]) for i in range(len(el) - 1)]
        for name, value in (
            ("e_knots", e),
            ("rate_knots", r),
            ("alpha", alpha),
            ("_e", el),
            ("_r", rl),
            ("_s", slopes),
        ):
            object.__setattr__(self, name, value)

    def rate(self, e: float) -> float:
        """NCT error rate de/dt (m/s) at error ``e`` (m), scalar fast path.

        ``-sign(e) * interp(|e|)``, held at the last knot's rate beyond the last knot.
        """
        a = e if e >= 0.0 else -e
        el = self._e
        if a >= el[-1]:
            r = self._r[-1]
        else:
            if a != a:
                raise ValueError("NCT rate of a NaN error")
            i = bisect_right(el, a) - 1
            r = self._r[i] + self._s[i] * (a - el[i])
        return -r if e > 0.0 else r

    def rate_array(self, e: np.ndarray) -> np.ndarray:
        """Vectorised ``rate``: NCT error rate (m/s) for an array of errors (m)."""
        e = np.asarray(e, dtype=float)
        return -np.sign(e) * np.interp(np.abs(e), self.e_knots, self.rate_knots)

    @property
    def e_max(self) -> float:
        """Last knot (m): beyond it the NCT rate is constant."""
        return self._e[-1]

    @property
    def rate_max(self) -> float:
        """Largest NCT rate magnitude (m/s)."""
        return self._r[-1]

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python form (lists and floats) for YAML or a service message."""
        return {"e_knots": list(self._e), "rate_knots": list(self._r), "alpha": self.alpha}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Nct:
        """Inverse of ``to_dict``; validates like the constructor."""
        missing = {"e_knots", "rate_knots", "alpha"} - set(d)
        if missing:
            raise ValueError(f"NCT dict lacks {sorted(missing)}")
        return cls(
            np.asarray(d["e_knots"], float), np.asarray(d["rate_knots"], float), float(d["alpha"])
        )

    @classmethod
    def linear(cls, alpha: float, e_max: float = 1.0) -> Nct:
        """Pure straight-line NCT ``de/dt = -alpha e`` up to ``e_max`` (m), held beyond.

        The default ``e_max`` of 1 m exceeds the 55 mm travel, so the line is unbounded in
        practice. Used by the P-only ultimate-gain test near the origin (where only the
        straight part matters) and by the Section 6 studies.
        """
        e_max = float(e_max)
        if not math.isfinite(e_max) or e_max <= 0.0:
            raise ValueError(f"e_max must be finite and > 0, got {e_max!r}")
        return cls(np.array([0.0, e_max]), np.array([0.0, float(alpha) * e_max]), alpha)


@dataclass(frozen=True, eq=False)
class NctBuild:
    """Result of ``build_nct``: the NCT and what the open-loop run gave on the way.

    Attributes
    ----------
    nct : Nct
        The NCT.
    alpha : float
        Inclination of its straight part (1/s).
    xf : float
        Final displacement of the run, rest position minus start position (m), signed.
    ur : float
        Constant current of the run (A), signed.
    tr : float
        Duration of the constant current (s).
    K : float
        Macro-model gain xf / (ur tr), Eq. (2) (m/(A s)).
    e_join : float
        Error at which the straight line joins the measured branch (m).
    circling_radius : float
        Largest |e| after the trajectory first reaches the origin (m).
    e, rate : ndarray
        Raw phase plane of the deceleration part, from the velocity peak to the end of the
        record: error (m) and error rate de/dt (m/s), both in the frame where the run
        moved towards +x (so e > 0 and de/dt < 0 on approach, like ``nct.rate_array``).
    """

    nct: Nct
    alpha: float
    xf: float
    ur: float
    tr: float
    K: float
    e_join: float
    circling_radius: float
    e: np.ndarray
    rate: np.ndarray


def isotonic_increasing(y: np.ndarray) -> np.ndarray:
    """Least-squares nondecreasing fit of ``y`` (pool-adjacent-violators algorithm)."""
    values: list[float] = []
    weights: list[int] = []
    for yi in np.asarray(y, dtype=float).tolist():
        values.append(yi)
        weights.append(1)
        while len(values) > 1 and values[-2] > values[-1]:
            w = weights[-2] + weights[-1]
            values[-2] = (values[-2] * weights[-2] + values[-1] * weights[-1]) / w
            weights[-2] = w
            values.pop()
            weights.pop()
    return np.repeat(values, weights)


def build_nct(
    t: np.ndarray,
    x: np.ndarray,
    v: np.ndarray,
    current: np.ndarray,
    *,
    join_factor: float = 2.0,
    e_join: float | None = None,
    n_knots: int = 64,
    current_threshold: float = 1e-6,
    rest_window_s: float | None = None,
) -> NctBuild:
    """Build the NCT from an open-loop run, Section 3.2 steps (i)-(ii), Fig. 5.

    The run starts at rest, applies a constant current ``ur`` for ``tr`` and then zero
    until the table is at rest again. Samples are taken as zero-order-hold: ``current[k]``
    is applied from ``t[k]`` to ``t[k+1]``, so ``tr = t[k_off] - t[k_on]``.

    Steps:

    1. ``ur`` = mean current over the samples with ``|current| > current_threshold``
       (they must form one contiguous block); the direction of the run is ``sign(ur)``
       and everything below is mirrored so the run moves towards +x.
    2. Rest position = mean of x over the last ``rest_window_s`` of the record (default:
       the last 10 % of the samples after the current drops); ``xf`` = rest minus the
       start position (mean of x before the current rises, or ``x[0]``); K by Eq. (2).
    3. Deceleration part: from the velocity peak after the current drops to the end.
       ``e = x_rest - x``, ``de/dt = -v``.
    4. Circling: the first sample where ``e <= 0`` or ``v <= 0`` marks the arrival at the
       origin; ``circling_radius`` = max |e| from there on (the nut-spring overshoot and
       its ~77 Hz ring).
    5. Join point ``e_join = join_factor * circling_radius`` unless given. Why a factor:
       the ring shapes the whole curve for |e| up to the circling radius, and the branch
       just outside it is still bent by the spring releasing (the approach crosses e = 0
       at a finite rate); twice the radius puts the join on the friction-dominated part.
       With the notes' 0.35 um circling this joins near 0.7 um, where the Coulomb law
       v = sqrt(2 a d), a = 0.081 m/s^2, gives about 480 1/s (paper: 505 1/s).
    6. The approach branch (velocity peak to arrival) as |de/dt| against e, sorted by e,
       is made nondecreasing by isotonic regression (it removes the sensor-quantisation
       noise that a backward-difference velocity carries; pass an already smoothed ``v``
       if you have one), resampled onto ``n_knots`` geometrically spaced knots from
       ``e_join`` to the largest measured error, and prefixed with the straight line
       through the origin of slope ``alpha = rate(e_join) / e_join``: the NCT is
       continuous at ``e_join``. Beyond the largest measured error it holds the
       (isotonic) maximum rate.

    Parameters
    ----------
    t, x, v, current : array_like
        Time (s), table displacement (m), velocity (m/s) and applied current (A).
    join_factor : float
        e_join / circling_radius when ``e_join`` is not given, >= 1.
    e_join : float, optional
        Join point (m), overriding ``join_factor``.
    n_knots : int
        Number of knots of the measured branch, >= 2.
    current_threshold : float
        |current| (A) above which a sample counts as driven.
    rest_window_s : float, optional
        Length of the end of the record averaged for the rest position (s).

    Returns
    -------
    NctBuild
    """
    t, x, v, current = (np.asarray(a, dtype=float).ravel() for a in (t, x, v, current))
    n = t.size
    if not (x.size == v.size == current.size == n) or n < 10:
        raise ValueError("t, x, v, current must have equal lengths of at least 10 samples")
    if not all(np.all(np.isfinite(a)) for a in (t, x, v, current)):
        raise ValueError("open-loop samples must be finite")
    if np.any(np.diff(t) <= 0.0):
        raise ValueError("t must be strictly ascending")
    if not join_factor >= 1.0 or not math.isfinite(join_factor):
        raise ValueError(f"join_factor must be finite and >= 1, got {join_factor!r}")
    if n_knots < 2:
        raise ValueError(f"n_knots must be >= 2, got {n_knots!r}")

    on = np.flatnonzero(np.abs(current) > current_threshold)
    if on.size == 0:
        raise ValueError("no driven samples: |current| never exceeds current_threshold")
    k_on, k_off = int(on[0]), int(on[-1]) + 1
    if on.size != k_off - k_on:
        raise ValueError("the driven samples must form one contiguous block")
    if k_off >= n - 2:
        raise ValueError("the record ends before the table can decelerate")
    ur = float(np.mean(current[k_on:k_off]))
    tr = float(t[k_off] - t[k_on])
    s = 1.0 if ur > 0.0 else -1.0

    x0 = float(np.mean(x[:k_on])) if k_on > 0 else float(x[0])
    if rest_window_s is None:
        k_rest = n - max(1, (n - k_off) // 10)
    else:
        k_rest = int(np.searchsorted(t, t[-1] - float(rest_window_s)))
        k_rest = min(max(k_rest, k_off), n - 1)
    x_rest = float(np.mean(x[k_rest:]))
    xf = x_rest - x0

    vn = s * v
    k_peak = k_off + int(np.argmax(vn[k_off:]))
    e = s * (x_rest - x[k_peak:])
    vd = vn[k_peak:]
    if e[0] <= 0.0 or vd[0] <= 0.0:
        raise ValueError("the table does not approach its rest position after the drive")
    arrived = np.flatnonzero((e <= 0.0) | (vd <= 0.0))
    k_arr = int(arrived[0]) if arrived.size else e.size
    if k_arr < 2:
        raise ValueError("too few samples on the approach branch")
    circling = float(np.max(np.abs(e[k_arr:]))) if k_arr < e.size else float(np.min(e))

    e_branch = e[:k_arr]
    order = np.argsort(e_branch, kind="stable")
    e_sorted = e_branch[order]
    r_iso = isotonic_increasing(vd[:k_arr][order])

    if e_join is None:
        e_join = join_factor * circling
    e_join = float(e_join)
    e_top = float(e_sorted[-1])
    e_low = float(e_sorted[0])
    if not (e_low <= e_join < e_top):
        # below the smallest measured error the rate would be the edge rate held, and
        # alpha = rate / e_join would grow without bound
        raise ValueError(
            f"e_join {e_join!r} m must lie inside the measured branch [{e_low!r}, "
            f"{e_top!r}) m"
        )
    r_join = float(np.interp(e_join, e_sorted, r_iso))
    if r_join <= 0.0:
        raise ValueError("the measured rate at e_join is not positive")
    alpha = r_join / e_join

    e_knots = np.geomspace(e_join, e_top, n_knots)
    r_knots = np.interp(e_knots, e_sorted, r_iso)
    r_knots[0] = r_join
    nct = Nct(np.concatenate(([0.0], e_knots)), np.concatenate(([0.0], r_knots)), alpha)
    return NctBuild(
        nct=nct,
        alpha=alpha,
        xf=xf,
        ur=ur,
        tr=tr,
        K=k_from_open_loop(xf, ur, tr),
        e_join=e_join,
        circling_radius=circling,
        e=e,
        rate=-vd,
    )
