"""The paper's whole design procedure and evaluation, as one function over a Stage.

open loop -> NCT, alpha, K (Section 3.2) -> KPu by the P-only test -> zeta_prac (Eq. 4)
-> compensators A, B, C at the margin of safety (Fig. 10) -> Fig. 9 stability-limit
check -> Fig. 11 10 nm steps -> Fig. 13 antiwindup comparison -> Fig. 15 step series
-> Fig. 16 5 nm staircases cold and after warm-up.

The tuner node's full-tuning service, the offline paper script and the tests all call
`run_procedure`; `summarise` and `paper_table` turn its results into the paper table.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import experiments as ex
from .design import (
    Compensator,
    design_compensators,
    linear_zeta_limit,
    macro_model,
    zeta_prac,
)
from .metrics import StaircaseResult, StepMetrics
from .stage import Stage

PAPER = {
    "alpha_1_s": 505.0,
    "K_mm_per_As": 32.3,
    "KPu_As_per_mm": 2.4,
    "overshoot_no_aw_percent": 9.3,
    "overshoot_aw_percent_max": 0.01,
    "accuracy_nm": 10.0,
    "resolution_nm": 5.0,
    "fig9_gap_percent": 16.0,
}
"""The paper's numbers (Sections 3-6); the Fig. 9 gap is Case 2's 16% for Tfmax 0.046."""


@dataclass(frozen=True)
class ProcedureConfig:
    """What the procedure runs. SI units; defaults are the paper's experiments."""

    open_loop_current_a: float = 6.0
    open_loop_duration_s: float = 0.2
    open_loop_record_s: float = 1.5
    kpu_step_m: float = 1e-6
    fig9_omega_n_T: tuple[float, ...] = (0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4)
    compensators_omega_n_T: tuple[float, float, float] = (0.02, 0.1, 0.3)
    margin: float = 0.6
    resolution_step_m: float = 10e-9
    antiwindup_step_m: float = 20e-3
    step_heights_m: tuple[float, ...] = (100e-9, 1e-6, 10e-6, 100e-6, 1e-3, 10e-3, 20e-3)
    staircase_step_m: float = 5e-9
    staircase_steps: int = 6
    staircase_dwell_s: float = 0.2
    warm_up_duration_s: float = 40.0
    start_m: float = 5e-3
    band_m: float = 10e-9
    stability_check: bool = True
    """Run the Fig. 9 stability-limit check."""
    steps: bool = True
    """Run the Fig. 13 antiwindup comparison and the Fig. 15 step series."""
    resolution: bool = True
    """Run the Fig. 16 staircases and the warm-up between them."""

    def quick(self) -> ProcedureConfig:
        """The same pipeline with a reduced step series and Fig. 9 grid (for tests)."""
        from dataclasses import replace

        return replace(
            self,
            fig9_omega_n_T=(0.02, 0.1, 0.3),
            step_heights_m=(100e-9, 1e-3, 20e-3),
            warm_up_duration_s=5.0,
        )


def step_duration_s(height_m: float) -> float:
    """Record length for a step: 0.4 s plus 50 ms per mm (20 mm settles in ~0.6 s)."""
    return 0.4 + 50.0 * abs(height_m)


@dataclass
class ProcedureResults:
    config: ProcedureConfig
    open_loop: ex.OpenLoopResult
    ultimate: ex.UltimateGainResult
    compensators: list[Compensator]
    fig11: dict[str, ex.StepResult]
    fig9: list[ex.StabilityLimitPoint] = field(default_factory=list)
    fig9_zeta_prac: list[float] = field(default_factory=list)
    fig9_linear: list[float] = field(default_factory=list)
    fig13: dict[str, ex.StepResult] = field(default_factory=dict)
    fig15: dict[float, ex.StepResult] = field(default_factory=dict)
    fig16_cold: ex.StaircaseRun | None = None
    fig16_warm: ex.StaircaseRun | None = None
    warmth_after_warm_up: float | None = None
    log: list[str] = field(default_factory=list)


def run_procedure(
    stage: Stage, cfg: ProcedureConfig = ProcedureConfig(), progress: ex.Progress = ex._quiet
) -> ProcedureResults:
    T = stage.sample_period_s
    progress("open-loop experiment", 0.0)
    ol = ex.open_loop_experiment(
        stage, cfg.open_loop_current_a, cfg.open_loop_duration_s, cfg.open_loop_record_s,
        start_m=cfg.start_m,
    )
    nct, alpha, K = ol.nct, ol.alpha, ol.K
    progress(f"alpha {alpha:.0f} 1/s, K {K * 1e3:.1f} mm/(A s); ultimate-gain search", 0.05)
    ug = ex.ultimate_gain_search(stage, nct, step_m=cfg.kpu_step_m, start_m=cfg.start_m)
    progress(f"KPu {ug.kpu / 1e3:.3f} A s/mm", 0.1)
    comps = design_compensators(ug.kpu, alpha, K, T, cfg.compensators_omega_n_T, cfg.margin)
    res = ProcedureResults(cfg, ol, ug, comps, {})
    if cfg.stability_check:
        Am, Bm, Cm = macro_model(alpha, K)
        for i, wt in enumerate(cfg.fig9_omega_n_T):
            progress(f"Fig. 9 stability limit at omega_n T = {wt}",
                     0.1 + 0.2 * i / len(cfg.fig9_omega_n_T))
            z = zeta_prac(wt / T, ug.kpu, alpha, K)
            res.fig9_zeta_prac.append(z)
            res.fig9_linear.append(linear_zeta_limit(Am, Bm, Cm, T, alpha, K, wt, 1))
            res.fig9.append(ex.stability_limit_search(stage, nct, K, wt, 0.5 * z, 5.0 * z,
                                                      start_m=cfg.start_m))
    progress("Fig. 11 10 nm steps with A, B, C", 0.3)
    for c in comps:
        res.fig11[c.name] = ex.step_test(stage, ex.nctf_setup(c, nct), cfg.resolution_step_m,
                                         0.3, start_m=cfg.start_m, band_m=cfg.band_m,
                                         tag=f"fig11:{c.name}")
    C = comps[-1]
    if cfg.steps:
        progress("Fig. 13 antiwindup on/off, 20 mm", 0.4)
        for name, aw in (("without", False), ("with", True)):
            # both from the cold stage: the run without antiwindup alone warms it by a
            # tenth of the warm-up, which would otherwise favour the run after it
            stage.move_to_rest(cfg.start_m, cold=True)
            res.fig13[name] = ex.step_test(
                stage, ex.nctf_setup(C, nct, aw), cfg.antiwindup_step_m,
                step_duration_s(cfg.antiwindup_step_m) + 0.6, start_m=cfg.start_m,
                band_m=cfg.band_m, tag=f"fig13:{name}")
        for i, h in enumerate(cfg.step_heights_m):
            progress(f"Fig. 15 step {_height(h)}", 0.5 + 0.2 * i / len(cfg.step_heights_m))
            res.fig15[h] = ex.step_test(stage, ex.nctf_setup(C, nct), h, step_duration_s(h),
                                        start_m=cfg.start_m, band_m=cfg.band_m, tag="fig15")
    if cfg.resolution:
        progress("Fig. 16 5 nm staircase, cold", 0.7)
        stair = dict(step_m=cfg.staircase_step_m, n_steps=cfg.staircase_steps,
                     dwell_s=cfg.staircase_dwell_s, start_m=cfg.start_m)
        stage.move_to_rest(cfg.start_m, cold=True)  # "cold": Table 1 friction, as named
        res.fig16_cold = ex.staircase_test(stage, ex.nctf_setup(C, nct), **stair,
                                           tag="fig16:cold")
        progress(f"warm-up {cfg.warm_up_duration_s:.0f} s", 0.75)
        ex.warm_up_run(stage, ex.nctf_setup(C, nct), duration_s=cfg.warm_up_duration_s)
        res.warmth_after_warm_up = getattr(getattr(stage, "plant", None), "warmth", None)
        progress("Fig. 16 5 nm staircase, warm", 0.95)
        res.fig16_warm = ex.staircase_test(stage, ex.nctf_setup(C, nct), **stair,
                                           tag="fig16:warm")
    progress("done", 1.0)
    return res


# -- summaries ---------------------------------------------------------------------------
@dataclass
class PaperSummary:
    """What the paper table needs, from a live run or rebuilt from a bag (SI units)."""

    alpha: float
    K: float
    kpu: float
    fig9: list[tuple[float, float, float, float]] = field(default_factory=list)
    """(omega_n T, NCTF zeta limit, zeta_prac, linear zeta limit) per point."""
    fig11: list[tuple[str, StepMetrics]] = field(default_factory=list)
    """(compensator name, 10 nm step metrics), A to C."""
    fig13: dict[str, StepMetrics] = field(default_factory=dict)
    """"without" / "with" antiwindup, 20 mm step."""
    fig15: dict[float, StepMetrics] = field(default_factory=dict)
    fig16: dict[str, StaircaseResult] = field(default_factory=dict)
    """"cold" / "warm" 5 nm staircase."""


def summarise(res: ProcedureResults) -> PaperSummary:
    """The live procedure's results as a PaperSummary."""
    return PaperSummary(
        alpha=res.open_loop.alpha, K=res.open_loop.K, kpu=res.ultimate.kpu,
        fig9=[(p.omega_n_T, p.zeta_limit, z, lin) for p, z, lin in
              zip(res.fig9, res.fig9_zeta_prac, res.fig9_linear, strict=True)],
        fig11=[(c.name, res.fig11[c.name].metrics) for c in res.compensators],
        fig13={k: r.metrics for k, r in res.fig13.items()},
        fig15={h: r.metrics for h, r in res.fig15.items()},
        fig16={k: sc.resolution for k, sc in (("cold", res.fig16_cold),
                                              ("warm", res.fig16_warm)) if sc is not None},
    )


def fig9_mean_gap(points: list[tuple[float, float, float, float]]) -> float:
    """Mean relative gap |zeta_limit - zeta_prac| / zeta_prac over the Fig. 9 points."""
    gaps = [abs(zl - zp) / zp for _, zl, zp, _ in points if math.isfinite(zl)]
    return float(np.mean(gaps)) if gaps else math.nan


@dataclass(frozen=True)
class TableRow:
    quantity: str
    paper: str
    emulation: str
    meets: bool
    claim: str


def paper_table(s: PaperSummary) -> list[TableRow]:
    """Paper versus emulation, each row with the claim it checks."""
    rows: list[TableRow] = []
    alpha, K, kpu = s.alpha, s.K * 1e3, s.kpu / 1e3

    def within(v: float, ref: float, tol: float) -> bool:
        return abs(v - ref) <= tol * ref

    rows.append(TableRow("alpha [1/s]", "505", f"{alpha:.0f}", within(alpha, 505, 0.25),
                         "within 25%"))
    rows.append(TableRow("K [mm/(A s)]", "32.3", f"{K:.1f}", within(K, 32.3, 0.25),
                         "within 25%"))
    rows.append(TableRow("KPu [A s/mm] (1 um step)", "2.4", f"{kpu:.2f}",
                         within(kpu, 2.4, 0.25), "within 25%"))
    if s.fig9:
        gap = fig9_mean_gap(s.fig9)
        above = all(zl > (lin if math.isfinite(lin) else 0.0) for _, zl, _, lin in s.fig9)
        rows.append(TableRow("Fig. 9 mean gap NCTF limit vs zeta_prac", "16% (Case 2)",
                             f"{gap * 100:.0f}%", gap <= 0.2 and above,
                             "<= 20% and above the linear limit"))
    if s.fig11:
        rises = [m.rise_time_s or math.inf for _, m in s.fig11]
        names = "/".join(n for n, _ in s.fig11)
        rows.append(TableRow(f"Fig. 11 10 nm step rise time {names} [ms]", "improves A->C",
                             "/".join(f"{r * 1e3:.1f}" for r in rises),
                             all(a > b for a, b in zip(rises, rises[1:], strict=False)),
                             "decreasing A->C"))
    if s.fig13:
        no_aw, aw = s.fig13["without"], s.fig13["with"]
        rows.append(TableRow("Fig. 13 overshoot without antiwindup", "9.3%",
                             f"{no_aw.overshoot * 100:.2f}%", no_aw.overshoot > 0.02,
                             "several percent"))
        rows.append(TableRow("Fig. 13 overshoot with antiwindup", "< 0.01%",
                             f"{aw.overshoot * 100:.4f}%", aw.overshoot < 1e-4, "< 0.01%"))
        ta, tb = no_aw.reach_time_s, aw.reach_time_s
        rows.append(TableRow("Fig. 13 time to reach +/-10 nm without/with [ms]", "unchanged",
                             f"{_ms(ta)} / {_ms(tb)}",
                             ta is not None and tb is not None and abs(ta - tb) <= 0.2 * tb,
                             "within 20%"))
        la, lb = no_aw.limit_after_arrival_s, aw.limit_after_arrival_s
        if la is not None and lb is not None:
            rows.append(TableRow(
                "Fig. 13 current at its limit after first reaching the target, "
                "without/with [ms]", "with: only while reaching", f"{_ms(la)} / {_ms(lb)}",
                lb == 0.0 and la > 0.0, "0 with, > 0 without"))
    for h, m in s.fig15.items():
        ok = m.settling_time_s is not None and abs(m.steady_state_error_m) < 10e-9
        rows.append(TableRow(f"Fig. 15 step {_height(h)}: |steady error| [nm]", "< 10",
                             f"{abs(m.steady_state_error_m) * 1e9:.1f} (settled in "
                             f"{_ms(m.settling_time_s)} ms)", ok, "settles within +/-10 nm"))
    for name, rr in s.fig16.items():
        rows.append(TableRow(f"Fig. 16 5 nm staircase, {name}", "resolved",
                             f"{sum(rr.resolved)}/{len(rr.resolved)} steps",
                             all(rr.resolved), "every 5 nm step resolved"))
    return rows


def _height(h: float) -> str:
    return f"{h * 1e9:g} nm" if h < 1e-6 else (f"{h * 1e6:g} um" if h < 1e-3 else f"{h * 1e3:g} mm")


def _ms(t: float | None) -> str:
    return "never" if t is None else f"{t * 1e3:.0f}"


def format_table(rows: list[TableRow]) -> str:
    """The table as Markdown."""
    out = ["| quantity | paper | emulation | claim | meets |", "| --- | --- | --- | --- | --- |"]
    out += [f"| {r.quantity} | {r.paper} | {r.emulation} | {r.claim} | "
            f"{'yes' if r.meets else 'NO'} |" for r in rows]
    return "\n".join(out)
