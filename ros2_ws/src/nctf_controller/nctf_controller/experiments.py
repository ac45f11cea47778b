"""The paper's experiments as functions over a Stage (paper Sections 3.2, 4 and 5).

Each function drives the stage only through the Stage interface (stage.py), so the same
code runs in-process on the plant core and, through the tuner node, on the ROS graph or
a real stage. Positions are SI metres; gains SI (A s/m, A/m).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
from scipy.signal import savgol_filter

from .control_law import Mode
from .design import Compensator, pi_gains
from .metrics import StaircaseResult, StepMetrics, staircase_resolution, step_metrics
from .nct import Nct, NctBuild, build_nct
from .stage import ControlSetup, RunRecord, Stage, samples

OSCILLATION_THRESHOLD_M = 30e-9
"""Amplitude above which a trial counts as oscillating: six times the ~5 nm sensor
noise band (detect_sustained_oscillation)."""
GAIN_TRIAL_STEP_M = 1e-6
"""Step of each trial of the ultimate-gain and stability-limit searches: the paper's
2.4 A s/mm is reported with a 1 um step (KPu depends on the excitation)."""
GAIN_TRIAL_DURATION_S = 0.5
"""Stage time of each such trial."""
KP_START_A_S_PER_M = 500.0
"""Where the ultimate-gain search starts raising KP (0.5 A s/mm, stable on any stage
the paper describes)."""
WARM_UP_HOLD = 10
"""Samples the warm-up's sinusoidal reference is held for (2 ms)."""

Progress = Callable[[str, float], None]
"""progress(message, fraction done in [0, 1])."""


def _quiet(_msg: str, _frac: float) -> None:
    return None


# -- open loop -> NCT, alpha, K ---------------------------------------------------------
@dataclass
class OpenLoopResult:
    build: NctBuild
    record: RunRecord
    velocity_m_s: np.ndarray
    """Velocity estimate used for the NCT (Savitzky-Golay derivative of the laser)."""

    @property
    def nct(self) -> Nct:
        return self.build.nct

    @property
    def alpha(self) -> float:
        return self.build.alpha

    @property
    def K(self) -> float:
        return self.build.K


def smoothed_velocity(x_m: np.ndarray, sample_period_s: float, window: int = 9) -> np.ndarray:
    """Velocity from quantised positions by a Savitzky-Golay derivative (quadratic fit).

    Offline only (it is non-causal): a 9-sample window (1.8 ms) averages the 1.24 nm
    quantisation while keeping the 77 Hz nut ring (13 ms period) intact.
    """
    return savgol_filter(x_m, window, 2, deriv=1, delta=sample_period_s)


def open_loop_experiment(
    stage: Stage,
    current_a: float = 6.0,
    duration_s: float = 0.2,
    record_s: float = 1.5,
    start_m: float = 5e-3,
    join_factor: float = 1.0,
) -> OpenLoopResult:
    """Steps (i)-(ii) of Section 3.2: constant current ur for tr, then zero until rest.

    Default 6 A for 0.2 s from 5 mm (about 42 mm of travel): the run reaches the
    amplifier's voltage limit, so the NCT carries "the friction and saturation effects"
    the paper builds it from and covers errors up to ~21 mm (the 20 mm step). On our
    stage it gives K = 35.5 mm/(A s) (Eq. 2 depends on ur and tr, see docs/physics.md).
    join_factor = 1: the straight line joins the measured curve at the circling radius,
    the largest |e| reached after the table first arrives at its rest point; inside it
    the curve is the pre-sliding ring, outside it the friction-dominated approach.
    """
    T = stage.sample_period_s
    n = samples(record_s, T)
    if samples(duration_s, T) >= n:
        raise ValueError("record_s must be longer than duration_s to see the deceleration")
    stage.move_to_rest(start_m)
    x0 = stage.position_m()
    setup = ControlSetup.open_loop(current_a, duration_s)
    rec = stage.run(setup, np.full(n, x0))
    if rec.fault:
        raise RuntimeError(f"open-loop run ended in a stage fault: {rec.fault}")
    v = smoothed_velocity(rec.laser_m, T)
    build = build_nct(rec.t_s, rec.laser_m, v, rec.command_a, join_factor=join_factor)
    stage.observe("open_loop", {"current_a": current_a, "duration_s": duration_s,
                                "x0_m": float(x0)},
                  rec, {"alpha_per_s": build.alpha, "k_m_per_a_s": build.K, "xf_m": build.xf,
                        "nct": build.nct.to_dict()})
    return OpenLoopResult(build=build, record=rec, velocity_m_s=v)


# -- oscillation detection and the ultimate-gain search ----------------------------------
@dataclass(frozen=True)
class OscillationVerdict:
    sustained: bool
    amplitude_m: float
    """Peak-to-peak error over the last window [m]."""
    growth: float
    """Peak-to-peak of the last window over that of the window before."""
    reason: str


def detect_sustained_oscillation(
    error_m: np.ndarray,
    sample_period_s: float,
    window_s: float = 0.1,
    min_amplitude_m: float = OSCILLATION_THRESHOLD_M,
    min_growth: float = 0.7,
) -> OscillationVerdict:
    """Continuous oscillation at the end of a run, robust to noise and to slow decay.

    The last two windows of the error are compared. Sustained means: the peak-to-peak
    in the last window exceeds `min_amplitude_m` (30 nm, six times the ~5 nm sensor
    noise, so noise alone never qualifies), AND it has not decayed: it is at least
    `min_growth` of the window before (a decaying ring loses more than 30% in 0.1 s
    at the damping seen here), AND the error crosses its mean at least 4 times (an
    oscillation, not a slow drift).
    """
    n = max(2, round(window_s / sample_period_s))
    if error_m.size < 2 * n:
        raise ValueError("run too short for two oscillation windows")
    last, before = error_m[-n:], error_m[-2 * n : -n]
    a_last, a_before = float(np.ptp(last)), float(np.ptp(before))
    growth = a_last / a_before if a_before > 0 else math.inf
    centred = last - last.mean()
    crossings = int(np.count_nonzero(np.diff(np.signbit(centred))))
    if a_last < min_amplitude_m:
        return OscillationVerdict(False, a_last, growth, "amplitude at noise level")
    if growth < min_growth:
        return OscillationVerdict(False, a_last, growth, "decaying")
    if crossings < 4:
        return OscillationVerdict(False, a_last, growth, "drift, not oscillation")
    return OscillationVerdict(True, a_last, growth, "sustained oscillation")


@dataclass
class GainTrial:
    kp: float
    verdict: OscillationVerdict


@dataclass
class UltimateGainResult:
    kpu: float
    """Smallest P-only gain found to oscillate continuously [A s/m]."""
    kp_stable: float
    """Largest gain found stable [A s/m]; kpu - kp_stable <= tolerance."""
    step_m: float
    trials: list[GainTrial] = field(default_factory=list)
    last_unstable: RunRecord | None = None


def _step_trial(
    stage: Stage, setup: ControlSetup, start_m: float, step_m: float, duration_s: float
) -> RunRecord:
    stage.move_to_rest(start_m)
    x0 = stage.position_m()
    n = samples(duration_s, stage.sample_period_s)
    return stage.run(setup, np.full(n, x0 + step_m))


def ultimate_gain_search(
    stage: Stage,
    nct: Nct,
    kp_start: float = KP_START_A_S_PER_M,
    kp_max: float = 20000.0,
    step_m: float = GAIN_TRIAL_STEP_M,
    start_m: float = 10e-3,
    duration_s: float = GAIN_TRIAL_DURATION_S,
    rel_tol: float = 0.02,
    abs_tol: float = 0.0,
    min_amplitude_m: float = OSCILLATION_THRESHOLD_M,
    progress: Progress = _quiet,
    max_bisections: int = 0,
) -> UltimateGainResult:
    """Practical stability limit (Section 4): P-only NCTF, raise KP until continuous
    oscillation appears after a step of `step_m` (KPu depends on the excitation; the
    paper's 2.4 A s/mm is reported with a 1 um step here).

    Brackets by raising KP by x1.5 from `kp_start` (which must be stable) up to the
    mandatory upper bound `kp_max`, then bisects (geometric mean) until the bracket is
    within `rel_tol` (relative) or `abs_tol` [A s/m], or for `max_bisections` trials if
    that is > 0. `min_amplitude_m` is the oscillation detector's amplitude threshold.
    """
    if not (0 < kp_start < kp_max and math.isfinite(kp_max)):
        raise ValueError("need 0 < kp_start < kp_max < inf (an upper bound is mandatory)")
    trials: list[GainTrial] = []
    last_bad: list[RunRecord] = []

    def unstable(kp: float) -> bool:
        rec = _step_trial(stage, ControlSetup.p_nctf(nct, kp), start_m,
                          step_m, duration_s)
        verdict = detect_sustained_oscillation(rec.error_m, stage.sample_period_s,
                                               min_amplitude_m=min_amplitude_m)
        if rec.fault:
            verdict = OscillationVerdict(True, verdict.amplitude_m, verdict.growth, rec.fault)
        trials.append(GainTrial(kp, verdict))
        stage.observe("ultimate_gain_trial", {"kp_a_s_per_m": kp, "step_m": step_m,
                                              "mode": str(Mode.P_NCTF)}, rec, asdict(verdict))
        if verdict.sustained:
            last_bad[:] = [rec]
        progress(f"KP {kp / 1e3:.3f} A s/mm: {verdict.reason}", min(0.9, len(trials) / 14))
        return verdict.sustained

    if unstable(kp_start):
        raise RuntimeError(f"kp_start {kp_start} A s/m already oscillates; lower it")
    bracket = _bracket_up(unstable, kp_start, kp_max)
    if bracket is None:
        raise RuntimeError(f"no sustained oscillation up to kp_max = {kp_max} A s/m")
    lo, hi = _bisect(unstable, *bracket, rel_tol, abs_tol, max_bisections)
    progress(f"KPu = {hi / 1e3:.3f} A s/mm", 1.0)
    return UltimateGainResult(hi, lo, step_m, trials, last_bad[0] if last_bad else None)


# -- NCTF stability limit (Fig. 9) -------------------------------------------------------
@dataclass
class StabilityLimitPoint:
    omega_n_T: float
    zeta_limit: float
    """Smallest zeta found unstable with the full PI NCTF (inf if none up to zeta_max)."""
    zeta_stable: float
    """Largest zeta found stable; nan if none was (every zeta down to 1e-3 oscillated)."""


def stability_limit_search(
    stage: Stage,
    nct: Nct,
    K: float,
    omega_n_T: float,
    zeta_start: float,
    zeta_max: float,
    step_m: float = GAIN_TRIAL_STEP_M,
    start_m: float = 10e-3,
    duration_s: float = GAIN_TRIAL_DURATION_S,
    rel_tol: float = 0.03,
    min_amplitude_m: float = OSCILLATION_THRESHOLD_M,
    abs_tol: float = 0.0,
) -> StabilityLimitPoint:
    """Fix omega_n*T and raise zeta with the PI NCTF (Eq. 3 gains) until instability;
    the bisection stops within `rel_tol` (relative) or `abs_tol` (in zeta)."""
    if not (0.0 < zeta_start < zeta_max and math.isfinite(zeta_max)):
        raise ValueError(f"need 0 < zeta_start < zeta_max < inf, got {zeta_start!r}, "
                         f"{zeta_max!r}")
    T = stage.sample_period_s
    omega_n = omega_n_T / T
    alpha = nct.alpha

    def unstable(zeta: float) -> bool:
        kp, ki = pi_gains(zeta, omega_n, alpha, K)
        setup = ControlSetup.nctf(nct, kp, ki)
        rec = _step_trial(stage, setup, start_m, step_m, duration_s)
        verdict = detect_sustained_oscillation(rec.error_m, T, min_amplitude_m=min_amplitude_m)
        stage.observe("stability_trial", {"zeta": zeta, "omega_n_T": omega_n_T,
                                          "kp_a_s_per_m": kp, "ki_a_per_m": ki,
                                          "step_m": step_m}, rec, asdict(verdict))
        return bool(rec.fault) or verdict.sustained

    if unstable(zeta_start):
        # Already unstable: walk down (the limit may lie below the expected start).
        hi, lo = zeta_start, zeta_start / 1.5
        while unstable(lo):
            hi, lo = lo, lo / 1.5
            if lo < 1e-3:
                return StabilityLimitPoint(omega_n_T, hi, math.nan)
    else:
        bracket = _bracket_up(unstable, zeta_start, zeta_max)
        if bracket is None:
            return StabilityLimitPoint(omega_n_T, math.inf, zeta_max)
        lo, hi = bracket
    lo, hi = _bisect(unstable, lo, hi, rel_tol, abs_tol)
    return StabilityLimitPoint(omega_n_T, hi, lo)


def _bracket_up(unstable: Callable[[float], bool], start: float, top: float,
                factor: float = 1.5) -> tuple[float, float] | None:
    """(stable, unstable) values around the boundary, raising a stable `start` by
    `factor` up to `top`; None if still stable at `top`."""
    lo = start
    while True:
        hi = min(lo * factor, top)
        if unstable(hi):
            return lo, hi
        if hi >= top:
            return None
        lo = hi


def _bisect(unstable: Callable[[float], bool], lo: float, hi: float, rel_tol: float,
            abs_tol: float = 0.0, max_steps: int = 0) -> tuple[float, float]:
    """Geometric bisection of a stable `lo` and an unstable `hi` down to the tolerance,
    or `max_steps` trials if that is > 0."""
    steps = 0
    while hi / lo - 1.0 > rel_tol and hi - lo > abs_tol and not 0 < max_steps <= steps:
        steps += 1
        mid = math.sqrt(lo * hi)
        if unstable(mid):
            hi = mid
        else:
            lo = mid
    return lo, hi


# -- step, staircase and warm-up tests ---------------------------------------------------
@dataclass
class StepResult:
    record: RunRecord
    metrics: StepMetrics
    height_m: float


def nctf_setup(comp: Compensator, nct: Nct, antiwindup: bool = True) -> ControlSetup:
    return ControlSetup.nctf(nct, comp.kp, comp.ki, antiwindup)


def step_test(
    stage: Stage,
    setup: ControlSetup,
    height_m: float,
    duration_s: float,
    start_m: float = 10e-3,
    band_m: float = 10e-9,
    tag: str = "",
) -> StepResult:
    """A step of `height_m` from rest at `start_m`; metrics as in Figs. 13-15.

    `tag` names the step in the bag's marker (e.g. "fig13:with") for the analysis."""
    rec = _step_trial(stage, setup, start_m, height_m, duration_s)
    if rec.fault:
        raise RuntimeError(f"step test ended in a stage fault: {rec.fault}")
    x0 = float(rec.laser_m[0])
    m = step_metrics(rec.t_s, rec.laser_m, x0, x0 + height_m, band_m=band_m,
                     saturated=rec.saturated)
    stage.observe("step", {"height_m": height_m, "x0_m": x0, "target_m": x0 + height_m,
                           "band_m": band_m, "tag": tag, **_setup_params(setup)}, rec,
                  asdict(m))
    return StepResult(rec, m, height_m)


def _setup_params(setup: ControlSetup) -> dict:
    o = setup.options
    return {"mode": str(setup.mode), "kp_a_s_per_m": float(o.get("kp", 0.0)),
            "ki_a_per_m": float(o.get("ki", 0.0)), "antiwindup": bool(o.get("antiwindup", True))}


@dataclass
class StaircaseRun:
    record: RunRecord
    step_m: float
    step_times_s: np.ndarray
    levels_m: np.ndarray
    resolution: StaircaseResult


def staircase_test(
    stage: Stage,
    setup: ControlSetup,
    step_m: float = 5e-9,
    n_steps: int = 6,
    dwell_s: float = 0.2,
    settle_s: float = 0.2,
    start_m: float = 10e-3,
    tag: str = "",
) -> StaircaseRun:
    """Fig. 16a: a staircase of `n_steps` references of `step_m` each, dwell `dwell_s`."""
    T = stage.sample_period_s
    if n_steps < 1:
        raise ValueError("n_steps must be at least 1")
    stage.move_to_rest(start_m)
    x0 = stage.position_m()
    n_settle, n_dwell = samples(settle_s, T), samples(dwell_s, T)
    levels = x0 + step_m * np.arange(n_steps + 1)
    ref = np.concatenate(
        [np.full(n_settle, levels[0])] + [np.full(n_dwell, lv) for lv in levels[1:]]
    )
    rec = stage.run(setup, ref)
    if rec.fault:
        raise RuntimeError(f"staircase ended in a stage fault: {rec.fault}")
    step_times = rec.t_s[n_settle + n_dwell * np.arange(n_steps)]
    res = staircase_resolution(rec.t_s, rec.laser_m, step_times, levels[1:],
                               start_level=levels[0])
    stage.observe("staircase", {"step_m": step_m, "n_steps": n_steps, "dwell_s": dwell_s,
                                "settle_s": settle_s, "levels_m": levels.tolist(),
                                "tag": tag, **_setup_params(setup)}, rec, asdict(res))
    return StaircaseRun(rec, step_m, step_times, levels, res)


WARM_UP_AMPLITUDE_M = 20e-3
WARM_UP_FREQUENCY_HZ = 0.6
WARM_UP_DURATION_S = 40.0
"""The warm-up run of Fig. 16b: 20 mm at 0.6 Hz for 40 s (paper, Section 5.4)."""


def warm_up_run(
    stage: Stage,
    setup: ControlSetup,
    amplitude_m: float = WARM_UP_AMPLITUDE_M,
    frequency_hz: float = WARM_UP_FREQUENCY_HZ,
    duration_s: float = WARM_UP_DURATION_S,
    centre_m: float = 27.5e-3,
    progress: Progress = _quiet,
    travel_m: tuple[float, float] = (0.0, 55e-3),
) -> RunRecord:
    """Section 5's warm-up: a sinusoidal reference (20 mm, 0.6 Hz, 40 s by default).

    The sweep centre_m +/- amplitude_m must lie inside `travel_m` (m, the paper's 55 mm),
    checked before the run rather than found as an end-stop fault after it."""
    T = stage.sample_period_s
    n = samples(duration_s, T)
    low, high = centre_m - abs(amplitude_m), centre_m + abs(amplitude_m)
    if not (travel_m[0] <= low and high <= travel_m[1]):
        raise ValueError(f"warm-up sweep [{low!r}, {high!r}] m leaves the travel "
                         f"[{travel_m[0]!r}, {travel_m[1]!r}] m")
    stage.move_to_rest(centre_m)
    # The sine is held for WARM_UP_HOLD samples (2 ms): the same reference in-process and
    # through the graph, where it travels as change points.
    k = np.arange(n) // WARM_UP_HOLD * WARM_UP_HOLD
    progress(f"warm-up: {duration_s:.0f} s of a {frequency_hz} Hz sine", 0.0)
    rec = stage.run(setup, centre_m + amplitude_m * np.sin(2 * np.pi * frequency_hz * k * T))
    stage.observe("warm_up", {"amplitude_m": amplitude_m, "frequency_hz": frequency_hz,
                              "duration_s": duration_s, **_setup_params(setup)}, rec,
                  {"max_abs_error_m": float(np.max(np.abs(rec.error_m))),
                   "rms_current_a": float(np.sqrt(np.mean(rec.current_a ** 2)))})
    if rec.fault:
        raise RuntimeError(f"warm-up ended in a stage fault: {rec.fault}")
    progress("warm-up done", 1.0)
    return rec
