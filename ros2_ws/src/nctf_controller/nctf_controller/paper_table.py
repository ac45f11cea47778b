"""The paper table: the procedure's results (live, or rebuilt from a bag) against the
paper's numbers, each row with the claim it checks.

`summarise` takes `procedure.run_procedure`'s results, `nctf_bringup.paper_report`
rebuilds the same PaperSummary from a bag; `paper_table` compares either with PAPER and
`format_table` writes the rows as Markdown (the main job's report).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from .metrics import StaircaseResult, StepMetrics

if TYPE_CHECKING:
    from .procedure import ProcedureResults


@dataclass(frozen=True)
class PaperValues:
    """The paper's reported numbers (Maeda and Sato 2008, Sections 3-6), SI units."""

    alpha_per_s: float = 505.0
    K_m_per_a_s: float = 32.3e-3
    kpu_a_s_per_m: float = 2400.0
    """With a 1 um step."""
    fig9_gap: float = 0.16
    """Case 2's mean gap between the NCTF stability limit and zeta_prac (Tfmax 0.046)."""
    overshoot_without_aw: float = 0.093
    overshoot_with_aw_max: float = 1e-4
    accuracy_m: float = 10e-9
    resolution_m: float = 5e-9


PAPER = PaperValues()

IDENTIFIED_TOLERANCE = 0.25
"""alpha, K and KPu must be within 25% of the paper's: our stage is an emulation of the
paper's Table 1, not the authors' machine (docs/reproduction.md)."""
FIG9_GAP_MAX = 0.2
"""The Fig. 9 mean gap that still reproduces the paper's 16%."""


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


def _within(v: float, ref: float, tol: float = IDENTIFIED_TOLERANCE) -> bool:
    return abs(v - ref) <= tol * ref


def paper_table(s: PaperSummary) -> list[TableRow]:
    """Paper versus emulation, each row with the claim it checks."""
    rows: list[TableRow] = []
    alpha, K_mm, kpu_mm = s.alpha, s.K * 1e3, s.kpu / 1e3
    paper_K_mm, paper_kpu_mm = PAPER.K_m_per_a_s * 1e3, PAPER.kpu_a_s_per_m / 1e3
    claim = f"within {IDENTIFIED_TOLERANCE:.0%}"
    rows.append(TableRow("alpha [1/s]", f"{PAPER.alpha_per_s:g}", f"{alpha:.0f}",
                         _within(alpha, PAPER.alpha_per_s), claim))
    rows.append(TableRow("K [mm/(A s)]", f"{paper_K_mm:g}", f"{K_mm:.1f}",
                         _within(K_mm, paper_K_mm), claim))
    rows.append(TableRow("KPu [A s/mm] (1 um step)", f"{paper_kpu_mm:g}", f"{kpu_mm:.2f}",
                         _within(kpu_mm, paper_kpu_mm), claim))
    if s.fig9:
        gap = fig9_mean_gap(s.fig9)
        above = all(zl > (lin if math.isfinite(lin) else 0.0) for _, zl, _, lin in s.fig9)
        rows.append(TableRow("Fig. 9 mean gap NCTF limit vs zeta_prac",
                             f"{PAPER.fig9_gap:.0%} (Case 2)", f"{gap:.0%}",
                             gap <= FIG9_GAP_MAX and above,
                             f"<= {FIG9_GAP_MAX:.0%} and above the linear limit"))
    if s.fig11:
        rises = [m.rise_time_s or math.inf for _, m in s.fig11]
        names = "/".join(n for n, _ in s.fig11)
        rows.append(TableRow(f"Fig. 11 10 nm step rise time {names} [ms]", "improves A->C",
                             "/".join(f"{r * 1e3:.1f}" for r in rises),
                             all(a > b for a, b in zip(rises, rises[1:], strict=False)),
                             "decreasing A->C"))
    if s.fig13:
        rows += _fig13_rows(s.fig13["without"], s.fig13["with"])
    accuracy_nm = PAPER.accuracy_m * 1e9
    for h, m in s.fig15.items():
        ok = m.settling_time_s is not None and abs(m.steady_state_error_m) < PAPER.accuracy_m
        rows.append(TableRow(f"Fig. 15 step {height_label(h)}: |steady error| [nm]",
                             f"< {accuracy_nm:g}",
                             f"{abs(m.steady_state_error_m) * 1e9:.1f} (settled in "
                             f"{_ms(m.settling_time_s)} ms)", ok,
                             f"settles within +/-{accuracy_nm:g} nm"))
    resolution_nm = PAPER.resolution_m * 1e9
    for name, rr in s.fig16.items():
        rows.append(TableRow(f"Fig. 16 {resolution_nm:g} nm staircase, {name}", "resolved",
                             f"{sum(rr.resolved)}/{len(rr.resolved)} steps",
                             all(rr.resolved), f"every {resolution_nm:g} nm step resolved"))
    return rows


def _fig13_rows(no_aw: StepMetrics, aw: StepMetrics) -> list[TableRow]:
    """The antiwindup comparison: overshoot without and with, time to the band, and how
    long the current stays at its limit once the table has reached the target."""
    band_nm = PAPER.accuracy_m * 1e9
    rows = [
        TableRow("Fig. 13 overshoot without antiwindup", f"{PAPER.overshoot_without_aw:.1%}",
                 f"{no_aw.overshoot * 100:.2f}%", no_aw.overshoot > 0.02, "several percent"),
        TableRow("Fig. 13 overshoot with antiwindup", f"< {PAPER.overshoot_with_aw_max:.2%}",
                 f"{aw.overshoot * 100:.4f}%", aw.overshoot < PAPER.overshoot_with_aw_max,
                 f"< {PAPER.overshoot_with_aw_max:.2%}"),
    ]
    ta, tb = no_aw.reach_time_s, aw.reach_time_s
    rows.append(TableRow(f"Fig. 13 time to reach +/-{band_nm:g} nm without/with [ms]",
                         "unchanged", f"{_ms(ta)} / {_ms(tb)}",
                         ta is not None and tb is not None and abs(ta - tb) <= 0.2 * tb,
                         "within 20%"))
    la, lb = no_aw.limit_after_arrival_s, aw.limit_after_arrival_s
    if la is not None and lb is not None:
        rows.append(TableRow(
            "Fig. 13 current at its limit after first reaching the target, "
            "without/with [ms]", "with: only while reaching", f"{_ms(la)} / {_ms(lb)}",
            lb == 0.0 and la > 0.0, "0 with, > 0 without"))
    return rows


def height_label(h: float) -> str:
    """A step height as the paper writes it: 10 nm, 1 um, 20 mm."""
    return f"{h * 1e9:g} nm" if h < 1e-6 else (f"{h * 1e6:g} um" if h < 1e-3 else f"{h * 1e3:g} mm")


def _ms(t: float | None) -> str:
    return "never" if t is None else f"{t * 1e3:.0f}"


def format_table(rows: list[TableRow]) -> str:
    """The table as Markdown."""
    out = ["| quantity | paper | emulation | claim | meets |", "| --- | --- | --- | --- | --- |"]
    out += [f"| {r.quantity} | {r.paper} | {r.emulation} | {r.claim} | "
            f"{'yes' if r.meets else 'NO'} |" for r in rows]
    return "\n".join(out)
