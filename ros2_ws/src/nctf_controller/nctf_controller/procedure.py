"""The paper's whole design procedure and evaluation, as one function over a Stage.

open loop -> NCT, alpha, K (Section 3.2) -> KPu by the P-only test -> zeta_prac (Eq. 4)
-> compensators A, B, C at the margin of safety (Fig. 10) -> Fig. 9 stability-limit
check -> Fig. 11 10 nm steps -> Fig. 13 antiwindup comparison -> Fig. 15 step series
-> Fig. 16 5 nm staircases cold and after warm-up.

The tuner node's full-tuning service, the offline paper script and the tests all call
`run_procedure`; `paper_table.summarise` and `paper_table.paper_table` turn its results
into the paper table.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from . import experiments as ex
from .design import (
    COMPENSATORS_OMEGA_N_T,
    MARGIN_OF_SAFETY,
    Compensator,
    design_compensators,
    linear_zeta_limit,
    macro_model,
    zeta_prac,
)
from .paper_table import height_label
from .stage import Stage


@dataclass(frozen=True)
class ProcedureConfig:
    """What the procedure runs. SI units; defaults are the paper's experiments."""

    open_loop_current_a: float = 6.0
    open_loop_duration_s: float = 0.2
    open_loop_record_s: float = 1.5
    kpu_step_m: float = ex.GAIN_TRIAL_STEP_M
    fig9_omega_n_T: tuple[float, ...] = (0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4)
    compensators_omega_n_T: tuple[float, float, float] = COMPENSATORS_OMEGA_N_T
    margin: float = MARGIN_OF_SAFETY
    resolution_step_m: float = 10e-9
    antiwindup_step_m: float = 20e-3
    step_heights_m: tuple[float, ...] = (100e-9, 1e-6, 10e-6, 100e-6, 1e-3, 10e-3, 20e-3)
    staircase_step_m: float = 5e-9
    staircase_steps: int = 6
    staircase_dwell_s: float = 0.2
    warm_up_duration_s: float = ex.WARM_UP_DURATION_S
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
            progress(f"Fig. 15 step {height_label(h)}", 0.5 + 0.2 * i / len(cfg.step_heights_m))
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
