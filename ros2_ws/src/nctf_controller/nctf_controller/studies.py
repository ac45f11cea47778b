"""The paper's Section 6 studies as an offline batch over the plant cores.

Maeda & Sato, Precision Engineering 32 (2008) 309-318, Section 6: does the design
procedure (open loop -> NCT, alpha, K -> KPu by the P-only test -> zeta_prac, Eq. 4)
carry over? For every object the NCTF stability limit (fix omega_n*T, raise zeta with the
PI NCTF until instability) is compared with zeta_prac; the paper's mean gaps are 10 %
(Case 1, Fig. 18), 16 % (Case 2, Fig. 20) and 6 % (Case 3, Fig. 21).

- Case 1 (Figs. 17-19): friction-free linear object K alpha_c / (s (s + alpha_obj))
  (ballscrew_sim.linear_object), controller alpha_c = 505 1/s, K = 32.3 mm/(A s).
  The NCT is the straight line ``Nct.linear(505)``: the paper fixes the controller's
  alpha and K to the real stage's values, and a friction-free object cannot give an NCT
  from an open-loop run (with alpha_obj = 0.001 1/s it coasts for ~1000 s; otherwise its
  deceleration is the viscous line of slope alpha_obj, i.e. the object's, not the
  controller's, inclination). Fig. 19 adds 1 um steps at several margins of safety.
- Case 2 (Fig. 20): the Fig. 2b plant with Tfmax in {0, 0.023, 0.046, 0.138} N m, the
  whole procedure per object. Tfmax = 0 leaves only viscous friction: the open-loop run
  decays exponentially (time constant J/Csd = 0.19 s) instead of stopping by Coulomb
  deceleration, so it uses 1 A for 0.3 s and a 4 s record (17 mm of travel; at rest to a
  few nm) and a fixed join point of 10 um (see ``open_loop_spec``).
- Case 3 (Fig. 21): the calibrated stage, cold, with the NCT's straight part at
  alpha_c in {250, 505, 750, 1010} 1/s: the line through the origin of slope alpha_c up
  to where it meets the measured deceleration curve (``nct_with_inclination``).

The plants' friction is held fixed (``warm_up_energy_j = 0``): each object is one
friction condition, not a stage that warms up over the hundreds of trials. Every trial
resets the plant and its laser noise generator with the same seed, so results do not
depend on the order in which the worker processes run the tasks.

SI units inside (m, s, A, A s/m, A/m); the paper's mm-based units only in the summary
text. Everything here is a pure function of its arguments returning dataclasses: the
tasks that ``nctf_bringup.sweeps`` runs on Dask workers (docs/sweeps.md); the CLI
(`sweep section6`) prints, plots and writes their results.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import numpy as np
from ballscrew_sim.linear_object import LinearObjectPlant
from ballscrew_sim.params import SECTION6_TFMAX_NM, StageParams, friction_condition, from_flat
from ballscrew_sim.plant import BallscrewPlant

from nctf_controller import experiments as ex
from nctf_controller.design import linear_kpu, linear_zeta_limit, macro_model, pi_gains, zeta_prac
from nctf_controller.in_process_stage import InProcessStage
from nctf_controller.nct import Nct, NctBuild, build_nct
from nctf_controller.stage import ControlSetup, samples

__all__ = [
    "CASE1_ALPHA_C",
    "CASE1_K",
    "PAPER_MEAN_GAP",
    "Fig19Result",
    "LimitPoint",
    "MarginResponse",
    "ObjectDesign",
    "ObjectResult",
    "OpenLoopSpec",
    "StudyConfig",
    "StudyObject",
    "StudyResults",
    "SummaryRow",
    "design_object",
    "format_summary",
    "limit_point",
    "make_stage",
    "margin_response",
    "mean_gap",
    "nct_with_inclination",
    "open_loop_spec",
    "results_to_dict",
    "stage_params",
    "study_objects",
    "summary_rows",
]

CASE1_ALPHA_C = 505.0
"""Controller NCT inclination of Case 1 (1/s): the real stage's alpha (Section 6.1)."""
CASE1_K = 32.3e-3
"""Controller macro-model gain of Case 1 (m/(A s)): the real stage's K (Section 6.1)."""
PAPER_MEAN_GAP = {1: 0.10, 2: 0.16, 3: 0.06}
"""The paper's mean gaps between zeta_prac and the NCTF limit: Figs. 18, 20, 21."""
SPARSE_OMEGA_N_T = (0.02, 0.1, 0.25, 0.4)
"""omega_n*T grid (rad) of Case 1 and of the non-nominal objects of Cases 2 and 3."""
DENSE_OMEGA_N_T = (0.02, 0.05, 0.1, 0.2, 0.3, 0.4)
"""omega_n*T grid (rad) of the nominal objects: Tfmax = 0.046 N m (Case 2) and
alpha_c = 505 1/s (Case 3; our copy of the notes omits it, the paper's text gives it)."""

# -- configuration ----------------------------------------------------------------------
@dataclass(frozen=True)
class StudyConfig:
    """What the Section 6 batch runs. SI units; defaults are the paper's grids.

    Attributes
    ----------
    case1_alpha_obj, case2_tfmax_nm, case3_alpha_c : tuple of float
        The objects of Cases 1-3: alpha_obj (1/s), Tfmax (N m), alpha_c (1/s).
    omega_n_T, nominal_omega_n_T : tuple of float
        omega_n*T grids (rad): the sparse one and the one of the nominal objects.
    fig19_alpha_obj, fig19_omega_n_T : float
        Fig. 19's object (1/s, must be one of case1_alpha_obj) and omega_n*T (rad).
    fig19_margins : tuple of float
        Margins of safety m: zeta = (1 - m) zeta_prac (Section 4.2).
    fig19_duration_s, fig19_trace_s : float
        Record length of each Fig. 19 step (s), and how much of it is kept for plots.
    step_m : float
        Step height of the KPu and stability-limit trials (m): 1 um, as for the paper's
        KPu (KPu depends on the excitation with friction, see docs/paper-notes.md).
    start_m : float
        Rest position before every trial (m).
    trial_s : float
        Record length of a trial (s); the oscillation detector reads its last 0.2 s.
    kpu_rel_tol, limit_rel_tol : float
        Bisection tolerances of the KPu and zeta-limit searches (relative).
    band_m : float
        Settling band of the Fig. 19 steps (m): the paper's 10 nm accuracy.
    seed : int
        Laser noise seed of every plant.
    """

    case1_alpha_obj: tuple[float, ...] = (0.001, 250.0, 505.0, 750.0)
    case2_tfmax_nm: tuple[float, ...] = SECTION6_TFMAX_NM
    case3_alpha_c: tuple[float, ...] = (250.0, 505.0, 750.0, 1010.0)
    omega_n_T: tuple[float, ...] = SPARSE_OMEGA_N_T
    nominal_omega_n_T: tuple[float, ...] = DENSE_OMEGA_N_T
    fig19_alpha_obj: float = 750.0
    fig19_omega_n_T: float = 0.25
    fig19_margins: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4, 0.6)
    fig19_duration_s: float = 0.3
    fig19_trace_s: float = 0.04
    step_m: float = 1e-6
    start_m: float = 5e-3
    trial_s: float = 0.5
    kpu_rel_tol: float = 0.01
    limit_rel_tol: float = 0.01
    band_m: float = 10e-9
    seed: int = 1

    def quick(self) -> StudyConfig:
        """Two objects per case and two omega_n*T points, same code path (for tests).

        Kept: the pure inertia and Fig. 19's object (Case 1), the viscous-only and the
        nominal friction (Case 2, so the Tfmax = 0 open loop is exercised), the smallest
        and largest inclination (Case 3), and all of Fig. 19's margins.
        """
        return replace(
            self,
            case1_alpha_obj=(0.001, 750.0),
            case2_tfmax_nm=(0.0, 0.046),
            case3_alpha_c=(250.0, 1010.0),
            omega_n_T=(0.02, 0.25),
            nominal_omega_n_T=(0.02, 0.25),
        )


@dataclass(frozen=True)
class StudyObject:
    """One object of Section 6: a case, the varied value, and its omega_n*T grid.

    ``value`` is alpha_obj (1/s) in Case 1, Tfmax (N m) in Case 2, alpha_c (1/s) in Case 3.
    ``stage`` changes further stage parameters of Cases 2 and 3 by their flat names
    (``ballscrew_sim.params.from_flat``, SI), as (name, value) pairs: how a user grid
    widens the paper's objects (other viscous friction, LuGre bristles, ...) with the
    same procedure. Empty for the paper's objects.
    """

    case: int
    value: float
    omega_n_T: tuple[float, ...]
    stage: tuple[tuple[str, float], ...] = ()

    @property
    def name(self) -> str:
        """Label as in the paper's figures, e.g. "alpha_obj = 750 1/s"."""
        unit = {1: ("alpha_obj", "1/s"), 2: ("Tfmax", "N m"), 3: ("alpha_c", "1/s")}
        what, u = unit[self.case]
        extra = "".join(f", {k.removeprefix('friction.')} = {v:g}" for k, v in self.stage)
        return f"{what} = {self.value:g} {u}{extra}"


def study_objects(cfg: StudyConfig) -> list[StudyObject]:
    """The objects of Cases 1-3 with their omega_n*T grids (Section 6.1-6.3)."""
    out = [StudyObject(1, a, cfg.omega_n_T) for a in cfg.case1_alpha_obj]
    out += [
        StudyObject(2, tf, cfg.nominal_omega_n_T if tf == 0.046 else cfg.omega_n_T)
        for tf in cfg.case2_tfmax_nm
    ]
    out += [
        StudyObject(3, a, cfg.nominal_omega_n_T if a == 505.0 else cfg.omega_n_T)
        for a in cfg.case3_alpha_c
    ]
    return out


def stage_params(obj: StudyObject) -> StageParams:
    """The Fig. 2b plant's parameters of a Case 2 or 3 object, its ``stage`` changes applied.

    Case 2 sets Tc = Tfmax = ``value`` (``friction_condition``), Case 3 keeps Table 1.
    """
    if obj.case == 2:
        if any(k == "friction.coulomb_nm" for k, _ in obj.stage):
            raise ValueError("a Case 2 object's Tfmax is its value, not a stage change")
        base = friction_condition(StageParams(), f"tfmax_{obj.value}")
        if not obj.stage:
            return base
        return from_flat({"friction.coulomb_nm": base.friction.coulomb_nm, **dict(obj.stage)})
    if obj.case == 3:
        return from_flat(dict(obj.stage)) if obj.stage else StageParams()
    raise ValueError(f"case {obj.case!r} has no ballscrew stage; Cases 2 and 3 have")


def make_stage(obj: StudyObject, cfg: StudyConfig) -> InProcessStage:
    """A fresh in-process stage for one object, friction held fixed (no warm-up)."""
    if obj.case == 1:
        if obj.stage:
            raise ValueError("Case 1's linear object has no stage parameters to change")
        plant: Any = LinearObjectPlant(obj.value, CASE1_K, CASE1_ALPHA_C, seed=cfg.seed,
                                       x0_m=cfg.start_m)
    elif obj.case in (2, 3):
        plant = BallscrewPlant(stage_params(obj), seed=cfg.seed, x0_m=cfg.start_m,
                               warm_up_energy_j=0.0)
    else:
        raise ValueError(f"unknown case {obj.case!r}; Section 6 has cases 1, 2, 3")
    return InProcessStage(plant)


# -- open loop and NCT ------------------------------------------------------------------
@dataclass(frozen=True)
class OpenLoopSpec:
    """Open-loop run of Section 3.2 step (i), and how its NCT is joined (step ii).

    Attributes
    ----------
    current_a, duration_s, record_s : float
        ur (A), tr (s) and the record length (s).
    join_factor : float
        e_join / circling radius when ``e_join_m`` is None (as ``build_nct``).
    e_join_m : float or None
        Fixed join point (m).
    """

    current_a: float = 6.0
    duration_s: float = 0.2
    record_s: float = 1.5
    join_factor: float = 1.0
    e_join_m: float | None = None


def open_loop_spec(tfmax_nm: float) -> OpenLoopSpec:
    """The open-loop run for a Coulomb friction Tfmax (N m).

    With friction: the procedure's run (6 A for 0.2 s, 1.5 s record, join at the circling
    radius), as ``procedure.run_procedure``. Without (Tfmax = 0): nothing stops the table
    but viscous friction, so the 6 A run still coasts after 1.5 s (it gives a wrong rest
    point, alpha = 23 1/s, K = 41 mm/(A s)) and, recorded to rest, stops 0.4 mm short of
    the 55 mm end stop. Instead 1 A for 0.3 s (below both amplifier limits: Eq. 2 then gives
    K = Km r / Csd exactly, whatever ur and tr) and a 4 s record (21 time constants).
    The phase-plane curve is then the straight line de/dt = -(Csd/J) e, and the ring
    near the origin is only ~0.25 um while the velocity estimate's noise (~0.5 um/s)
    swamps the curve below ~0.1 um, so the join is fixed at 10 um, where the rate
    (~53 um/s) is a hundred times the noise; any join on the clean line gives the same
    slope (5.34 1/s at 1, 10 and 100 um).
    """
    if tfmax_nm > 0.0:
        return OpenLoopSpec()
    return OpenLoopSpec(current_a=1.0, duration_s=0.3, record_s=4.0, e_join_m=10e-6)


def _open_loop(stage: InProcessStage, spec: OpenLoopSpec,
               start_m: float) -> tuple[NctBuild, ex.RunRecord, np.ndarray]:
    """The open-loop run and its NCT (``experiments.open_loop_experiment`` with e_join)."""
    T = stage.sample_period_s
    stage.move_to_rest(start_m)
    x0 = stage.position_m()
    setup = ControlSetup.open_loop(spec.current_a, spec.duration_s)
    rec = stage.run(setup, np.full(samples(spec.record_s, T), x0))
    if rec.fault:
        raise RuntimeError(f"open-loop run ended in a stage fault: {rec.fault}")
    v = ex.smoothed_velocity(rec.laser_m, T)
    build = build_nct(rec.t_s, rec.laser_m, v, rec.command_a, join_factor=spec.join_factor,
                      e_join=spec.e_join_m)
    return build, rec, v


def nct_with_inclination(
    rec: ex.RunRecord, velocity_m_s: np.ndarray, alpha_c: float, rel_tol: float = 1e-4
) -> NctBuild:
    """NCT whose straight part has inclination ``alpha_c`` (1/s), Section 6.3 (Fig. 21).

    The straight line de/dt = -alpha_c e through the origin is drawn until it meets the
    measured deceleration curve (Fig. 5b); from there on the NCT is the measured curve.
    That is ``build_nct`` with the join point e_join solving rate(e_join) / e_join =
    alpha_c, found by bisection on log(e_join). On the emulated stage rate/e falls
    monotonically with e (Coulomb deceleration: v/d = sqrt(2 a / d)), so the root is
    unique: about 4 um for 250 1/s and 0.6 um for 1010 1/s. Why not rescale the whole
    NCT: the paper changes only the inclination near the origin, and a join keeps the
    NCT continuous and equal to the measured curve farther out (same reaching phase).

    Parameters
    ----------
    rec : RunRecord
        The open-loop run.
    velocity_m_s : ndarray
        Its velocity estimate (m/s), as used for the NCT.
    alpha_c : float
        Wanted inclination (1/s), > 0.
    rel_tol : float
        Relative width of the final e_join bracket.

    Returns
    -------
    NctBuild
        ``alpha`` is within about ``rel_tol`` of ``alpha_c``.
    """
    if not (math.isfinite(alpha_c) and alpha_c > 0.0):
        raise ValueError(f"alpha_c must be finite and > 0, got {alpha_c!r}")

    def build(e_join: float) -> NctBuild:
        return build_nct(rec.t_s, rec.laser_m, velocity_m_s, rec.command_a, e_join=e_join)

    top = build_nct(rec.t_s, rec.laser_m, velocity_m_s, rec.command_a,
                    join_factor=1.0).nct.e_max  # the largest measured error
    grid = np.geomspace(top * 1e-6, top * 0.999, 61)
    alphas = []
    for e in grid:
        try:
            alphas.append(build(float(e)).alpha)
        except ValueError:
            alphas.append(math.nan)
    lo = hi = None
    for i in range(len(grid) - 1):
        if alphas[i] >= alpha_c > alphas[i + 1]:
            lo, hi = float(grid[i]), float(grid[i + 1])
            break
    if lo is None or hi is None:
        raise ValueError(f"no join point on the measured curve gives alpha_c = {alpha_c} 1/s "
                         f"(range {np.nanmin(alphas):.1f}-{np.nanmax(alphas):.1f} 1/s)")
    while hi / lo - 1.0 > rel_tol:
        mid = math.sqrt(lo * hi)
        if build(mid).alpha >= alpha_c:
            lo = mid
        else:
            hi = mid
    return build(math.sqrt(lo * hi))


# -- phase 1: design per object ---------------------------------------------------------
@dataclass
class ObjectDesign:
    """What the procedure gives for one object before the stability-limit search.

    Attributes
    ----------
    obj : StudyObject
    alpha : float
        NCT inclination (1/s).
    K : float
        Macro-model gain (m/(A s)), Eq. (2).
    nct : dict
        ``Nct.to_dict()`` (plain data, so it crosses process boundaries as is).
    kpu, kp_stable : float
        Ultimate gain of the P-only test and the largest stable gain found (A s/m).
    kpu_trials : int
        Number of P-only trials.
    kpu_linear_macro : float
        Linear P-only ultimate gain of the macro model (alpha, K) with one sample of
        delay (A s/m): what a model-based design would predict (Section 4).
    kpu_linear_exact : float or None
        Case 1 only: the same for the object itself, which is linear, so the simulated
        KPu must match it (a check of the search and the detector).
    open_loop : dict or None
        Cases 2 and 3: the run (ur, tr, record), xf, circling radius, e_join (SI).
    """

    obj: StudyObject
    alpha: float
    K: float
    nct: dict
    kpu: float
    kp_stable: float
    kpu_trials: int
    kpu_linear_macro: float
    kpu_linear_exact: float | None = None
    open_loop: dict | None = None


def _object_model(obj: StudyObject) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Case 1's object as a state-space model (current A -> position m); else None."""
    if obj.case != 1:
        return None
    A = np.array([[0.0, 1.0], [0.0, -obj.value]])
    B = np.array([[0.0], [CASE1_K * CASE1_ALPHA_C]])
    return A, B, np.array([[1.0, 0.0]])


def design_object(obj: StudyObject, cfg: StudyConfig) -> ObjectDesign:
    """Open loop -> NCT, alpha, K -> KPu by the P-only test, for one object (Section 6).

    The ultimate-gain search starts at 0.5 A s/mm (the procedure's default); if that
    already oscillates (the friction-free objects of Case 1 have KPu ~0.2 A s/mm), it
    restarts four times lower, up to three times.
    """
    stage = make_stage(obj, cfg)
    T = stage.sample_period_s
    ol_info = None
    if obj.case == 1:
        nct, K = Nct.linear(CASE1_ALPHA_C), CASE1_K
    else:
        tfmax = stage_params(obj).friction.coulomb_nm
        spec = open_loop_spec(tfmax)
        build, rec, v = _open_loop(stage, spec, cfg.start_m)
        if obj.case == 3:
            build = nct_with_inclination(rec, v, obj.value)
        nct, K = build.nct, build.K
        ol_info = {
            "current_a": spec.current_a, "duration_s": spec.duration_s,
            "record_s": spec.record_s, "xf_m": build.xf, "circling_radius_m":
            build.circling_radius, "e_join_m": build.e_join, "e_max_m": nct.e_max,
            "rate_max_m_s": nct.rate_max,
        }
    kp_start = 500.0
    for _ in range(4):
        try:
            ug = ex.ultimate_gain_search(stage, nct, kp_start=kp_start, step_m=cfg.step_m,
                                         start_m=cfg.start_m, duration_s=cfg.trial_s,
                                         rel_tol=cfg.kpu_rel_tol)
            break
        except RuntimeError as exc:
            if "already oscillates" not in str(exc):
                raise
            kp_start /= 4.0
    else:
        raise RuntimeError(f"{obj.name}: P-only NCTF oscillates even at {kp_start} A s/m")
    Am, Bm, Cm = macro_model(nct.alpha, K)
    model = _object_model(obj)
    exact = None if model is None else linear_kpu(*model, T, nct.alpha, 1)
    return ObjectDesign(obj, nct.alpha, K, nct.to_dict(), ug.kpu, ug.kp_stable,
                        len(ug.trials), linear_kpu(Am, Bm, Cm, T, nct.alpha, 1), exact,
                        ol_info)


# -- phase 2: stability limits and Fig. 19 ----------------------------------------------
@dataclass
class LimitPoint:
    """zeta_prac against the NCTF stability limit at one omega_n*T (Figs. 18, 20, 21).

    Attributes
    ----------
    omega_n_T : float
        rad.
    zeta_prac : float
        Eq. (4) with the object's KPu, alpha, K.
    zeta_limit : float
        Smallest zeta found unstable above the stable ones; nan if no zeta is stable
        (the search walked down below 1e-3), inf if stable up to 5 zeta_prac.
    zeta_stable : float
        Largest zeta found stable (nan if none).
    status : str
        "limit", "no stable zeta" or "stable up to zeta_max".
    zeta_linear_macro : float
        Linear sampled-data limit of the macro model (Jury, Fig. 8), nan if none.
    zeta_linear_exact : float or None
        Case 1: the object's own linear limit, which the NCTF limit must match.
    """

    omega_n_T: float
    zeta_prac: float
    zeta_limit: float
    zeta_stable: float
    status: str
    zeta_linear_macro: float
    zeta_linear_exact: float | None = None

    @property
    def gap(self) -> float:
        """Relative gap |zeta_limit - zeta_prac| / zeta_prac; nan without a limit."""
        if not math.isfinite(self.zeta_limit):
            return math.nan
        return abs(self.zeta_limit - self.zeta_prac) / self.zeta_prac


def _linear_limit(A, B, C, T: float, alpha: float, K: float, wt: float) -> float:
    try:
        return linear_zeta_limit(A, B, C, T, alpha, K, wt, 1)
    except ValueError:  # still stable at the top of the range
        return math.inf


def limit_point(design: ObjectDesign, omega_n_T: float, cfg: StudyConfig) -> LimitPoint:
    """NCTF stability limit at a fixed omega_n*T: raise zeta until instability (Sec. 6).

    The search (``experiments.stability_limit_search``, Eq. 3 gains, Eq. 6 antiwindup,
    1 um steps) starts at zeta_prac, the prediction: if stable there it raises zeta by
    x1.5 steps, if not it walks down by /1.5 until stable, then bisects. Starting at the
    prediction rather than low matters when the stable zeta form a narrow band: at
    omega_n*T = 0.4 on Case 1's alpha_obj = 750 object only 0.62 < zeta < 0.82 is stable
    (small zeta is integral-dominated and unstable too), which a start at 0.5 zeta_prac
    (0.52) would miss.
    """
    obj = design.obj
    stage = make_stage(obj, cfg)
    T = stage.sample_period_s
    nct = Nct.from_dict(design.nct)
    zp = zeta_prac(omega_n_T / T, design.kpu, design.alpha, design.K)
    p = ex.stability_limit_search(stage, nct, design.K, omega_n_T, zp, 5.0 * zp,
                                  step_m=cfg.step_m, start_m=cfg.start_m,
                                  duration_s=cfg.trial_s, rel_tol=cfg.limit_rel_tol)
    if math.isnan(p.zeta_stable):
        limit, status = math.nan, "no stable zeta"
    elif math.isinf(p.zeta_limit):
        limit, status = math.inf, "stable up to zeta_max"
    else:
        limit, status = p.zeta_limit, "limit"
    Am, Bm, Cm = macro_model(design.alpha, design.K)
    model = _object_model(obj)
    exact = None if model is None else _linear_limit(*model, T, design.alpha, design.K,
                                                     omega_n_T)
    return LimitPoint(omega_n_T, zp, limit, p.zeta_stable, status,
                      _linear_limit(Am, Bm, Cm, T, design.alpha, design.K, omega_n_T), exact)


@dataclass
class MarginResponse:
    """A 1 um step at one margin of safety (Fig. 19).

    Attributes
    ----------
    margin : float
        m, so that zeta = (1 - m) zeta_prac.
    zeta, kp, ki : float
        Damping ratio, KP (A s/m) and KI (A/m) by Eq. (3).
    overshoot : float
        Fraction of the step.
    overshoot_m, rise_time_s, settling_time_s, steady_ptp_m : float or None
        From ``metrics.step_metrics`` (settling into +-band_m; None if never).
    sustained : bool
        The oscillation detector's verdict on the record.
    good : bool
        No sustained oscillation, settled into +-band_m, and overshoot <= band_m: the
        response never leaves the paper's 10 nm accuracy band on the far side of the
        target (Section 5), so the 1 um step is positioned without visible ringing.
    t_s, x_m : list of float
        The first ``fig19_trace_s`` of the response (s, and m relative to the start).
    """

    margin: float
    zeta: float
    kp: float
    ki: float
    overshoot: float
    overshoot_m: float
    rise_time_s: float | None
    settling_time_s: float | None
    steady_ptp_m: float
    sustained: bool
    good: bool
    t_s: list[float] = field(repr=False)
    x_m: list[float] = field(repr=False)


def margin_response(design: ObjectDesign, margin: float, cfg: StudyConfig) -> MarginResponse:
    """Fig. 19: one 1 um step with zeta = (1 - margin) zeta_prac at fig19_omega_n_T."""
    if not 0.0 <= margin < 1.0:
        raise ValueError(f"margin must be in [0, 1), got {margin!r}")
    stage = make_stage(design.obj, cfg)
    T = stage.sample_period_s
    omega_n = cfg.fig19_omega_n_T / T
    zeta = (1.0 - margin) * zeta_prac(omega_n, design.kpu, design.alpha, design.K)
    kp, ki = pi_gains(zeta, omega_n, design.alpha, design.K)
    setup = ControlSetup.nctf(Nct.from_dict(design.nct), kp, ki)
    r = ex.step_test(stage, setup, cfg.step_m, cfg.fig19_duration_s, start_m=cfg.start_m,
                     band_m=cfg.band_m)
    m = r.metrics
    sustained = ex.detect_sustained_oscillation(r.record.error_m, T).sustained
    good = (not sustained and m.settling_time_s is not None and m.overshoot_m <= cfg.band_m)
    n = samples(cfg.fig19_trace_s, T)
    rec = r.record
    return MarginResponse(margin, zeta, kp, ki, m.overshoot, m.overshoot_m, m.rise_time_s,
                          m.settling_time_s, m.steady_state_ptp_m, sustained, good,
                          rec.t_s[:n].tolist(), (rec.laser_m[:n] - rec.laser_m[0]).tolist())


# -- the batch ---------------------------------------------------------------------------
@dataclass
class ObjectResult:
    design: ObjectDesign
    points: list[LimitPoint]


@dataclass
class Fig19Result:
    alpha_obj: float
    omega_n_T: float
    step_m: float
    zeta_prac: float
    responses: list[MarginResponse]

    @property
    def good_from_margin(self) -> float | None:
        """Smallest margin from which every larger margin tried is good (None if none)."""
        out = None
        for r in sorted(self.responses, key=lambda r: r.margin, reverse=True):
            if not r.good:
                break
            out = r.margin
        return out


@dataclass
class StudyResults:
    """One Section 6 batch as the summaries and figures read it (built from a sweep file
    by ``nctf_bringup.sweeps.study_results``)."""

    config: StudyConfig
    objects: list[ObjectResult]
    fig19: Fig19Result | None
    wall_time_s: float
    workers: int
    sample_period_s: float
    """T of every plant (s), to turn omega_n*T into omega_n."""


# -- summaries ---------------------------------------------------------------------------
def mean_gap(points: Sequence[LimitPoint]) -> float:
    """Mean relative gap |zeta_limit - zeta_prac| / zeta_prac over the points that have a
    limit (the paper's "average error of approximation"); nan if none has."""
    gaps = [p.gap for p in points if math.isfinite(p.gap)]
    return float(np.mean(gaps)) if gaps else math.nan


@dataclass(frozen=True)
class SummaryRow:
    """One line of the summary: an object, or a whole case (``object == "all"``)."""

    case: int
    object: str
    alpha: float | None
    K: float | None
    kpu: float | None
    n_points: int
    n_no_limit: int
    mean_gap: float
    paper_gap: float


def summary_rows(res: StudyResults) -> list[SummaryRow]:
    """Per object and per case: mean gap beside the paper's (10 %, 16 %, 6 %)."""
    rows = []
    for case in (1, 2, 3):
        objs = [o for o in res.objects if o.design.obj.case == case]
        if not objs:
            continue
        for o in objs:
            d = o.design
            rows.append(SummaryRow(case, d.obj.name, d.alpha, d.K, d.kpu, len(o.points),
                                   sum(not math.isfinite(p.gap) for p in o.points),
                                   mean_gap(o.points), PAPER_MEAN_GAP[case]))
        pts = [p for o in objs for p in o.points]
        rows.append(SummaryRow(case, "all", None, None, None, len(pts),
                               sum(not math.isfinite(p.gap) for p in pts), mean_gap(pts),
                               PAPER_MEAN_GAP[case]))
    return rows


def _fmt(v: float | None, scale: float, spec: str) -> str:
    return "" if v is None else format(v * scale, spec)


def format_summary(rows: Sequence[SummaryRow]) -> str:
    """The summary as a Markdown table (paper units: mm/(A s), A s/mm)."""
    out = ["| case | object | alpha [1/s] | K [mm/(A s)] | KPu [A s/mm] | points "
           "| without limit | mean gap | paper |",
           "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in rows:
        gap = "n/a" if math.isnan(r.mean_gap) else f"{r.mean_gap * 100:.1f}%"
        out.append(f"| {r.case} | {r.object} | {_fmt(r.alpha, 1.0, '.1f')} | "
                   f"{_fmt(r.K, 1e3, '.1f')} | {_fmt(r.kpu, 1e-3, '.3f')} | {r.n_points} | "
                   f"{r.n_no_limit} | {gap} | {r.paper_gap * 100:.0f}% |")
    return "\n".join(out)


def _plain(v: Any) -> Any:
    """Floats made JSON/YAML-safe: nan and inf become None and strings."""
    if isinstance(v, float):
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    if isinstance(v, dict):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.floating):
        return _plain(float(v))
    return v


def results_to_dict(res: StudyResults) -> dict[str, Any]:
    """Plain data (SI units) for results.json / results.yaml; nan is None."""
    objs = []
    for o in res.objects:
        d = asdict(o.design)
        d["object"] = {"case": o.design.obj.case, "name": o.design.obj.name,
                       "value": o.design.obj.value, "stage": dict(o.design.obj.stage)}
        del d["obj"]
        d["points"] = [{**asdict(p), "gap": p.gap} for p in o.points]
        d["mean_gap"] = mean_gap(o.points)
        objs.append(d)
    f19 = res.fig19
    fig19 = None if f19 is None else {
        "alpha_obj": f19.alpha_obj, "omega_n_T": f19.omega_n_T, "step_m": f19.step_m,
        "zeta_prac": f19.zeta_prac, "good_from_margin": f19.good_from_margin,
        "paper_good_from_margin": 0.3,
        "responses": [asdict(r) for r in f19.responses],
    }
    return _plain({
        "paper": "Maeda & Sato, Precision Engineering 32 (2008) 309-318, Section 6",
        "units": "SI: m, s, A; kpu A s/m, ki A/m, K m/(A s), alpha 1/s",
        "config": asdict(res.config),
        "wall_time_s": res.wall_time_s,
        "workers": res.workers,
        "sample_period_s": res.sample_period_s,
        "summary": [asdict(r) for r in summary_rows(res)],
        "objects": objs,
        "fig19": fig19,
    })
