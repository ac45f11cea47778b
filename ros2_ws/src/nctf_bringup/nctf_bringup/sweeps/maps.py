"""A sweep's results as the studies' summaries and as figures (stability maps, gaps).

``study_results`` rebuilds ``studies.StudyResults`` from the stored tasks of a stability
sweep, so the Section 6 summary table and ``results_to_dict`` read a sweep file as they
read the old in-memory batch. The figures:

- ``plot_map``: zeta_prac (Eq. 4, a line per object) with the NCTF limit (circles), the
  macro model's linear limit (+) and "no stable zeta" (triangles on the bottom edge)
  over omega_n*T, log-log as Figs. 8, 9, 18, 20, 21;
- ``plot_gaps``: the relative gap |zeta_limit - zeta_prac| / zeta_prac over omega_n*T,
  one panel per case with its mean gap beside the paper's;
- ``plot_margins``: Fig. 19's step responses;
- ``plot_antiwindup``: Fig. 13 points, time-to-reach ratio against the windup overshoot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from ballscrew_sim.params import StageParams
from nctf_controller.design import zeta_prac
from nctf_controller.studies import (
    PAPER_MEAN_GAP,
    Fig19Result,
    ObjectResult,
    StudyConfig,
    StudyResults,
    mean_gap,
)

from .tasks import AntiwindupPoint, Sweep

__all__ = ["margins_by_object", "plot_antiwindup", "plot_gaps", "plot_map", "plot_margins",
           "study_results"]


def study_results(sweep: Sweep, values: dict[str, Any], workers: int = 0,
                  wall_time_s: float = 0.0) -> StudyResults:
    """The objects (in sweep order) whose design is stored, each with the limit points
    stored for it, and Fig. 19 if the sweep names its object (``meta["fig19_object"]``)."""
    if sweep.study != "stability":
        raise ValueError(f"sweep {sweep.name!r} is not a stability study")
    objects = []
    for t in sweep.tasks:
        if t.kind != "design" or t.key not in values:
            continue
        pts = [values[p.key] for p in sweep.tasks
               if p.kind == "limit" and p.needs == t.key and p.key in values]
        objects.append(ObjectResult(values[t.key], sorted(pts, key=lambda p: p.omega_n_T)))
    cfg = StudyConfig(**{k: tuple(v) if isinstance(v, list) else v
                         for k, v in sweep.meta.get("config", {}).items()})
    T = StageParams().sample_period_s
    fig19 = None
    name = sweep.meta.get("fig19_object")
    dkey = f"design {name}"
    if name is not None and dkey in values:
        d = values[dkey]
        resp = [values[t.key] for t in sweep.tasks
                if t.kind == "margin" and t.needs == dkey and t.key in values]
        fig19 = Fig19Result(cfg.fig19_alpha_obj, cfg.fig19_omega_n_T, cfg.step_m,
                            zeta_prac(cfg.fig19_omega_n_T / T, d.kpu, d.alpha, d.K),
                            sorted(resp, key=lambda r: r.margin))
    return StudyResults(cfg, objects, fig19, wall_time_s, workers, T)


def margins_by_object(sweep: Sweep, values: dict[str, Any]) -> dict[str, list[Any]]:
    """Object name -> its stored margin responses, by margin (user grids' margins)."""
    out: dict[str, list[Any]] = {}
    for t in sweep.tasks:
        if t.kind == "margin" and t.key in values:
            out.setdefault(t.params["object"] + f", seed {t.params['seed']}", []).append(
                values[t.key])
    return {k: sorted(v, key=lambda r: r.margin) for k, v in out.items()}


def _log_axes(ax: Any, wt: Sequence[float]) -> None:
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    ax.set_xscale("log")
    ticks = [t for t in (0.01, 0.02, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 1.0)
             if min(wt) * 0.8 <= t <= max(wt) * 1.25]
    ax.set_xticks(ticks)
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("omega_n T [rad]")
    ax.grid(True, which="both", alpha=0.3)


def plot_map(objects: Sequence[ObjectResult], T: float, path: Path, title: str) -> None:
    """zeta_prac curves (lines) against NCTF limits (circles) and linear limits (+)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    all_wt = [p.omega_n_T for o in objects for p in o.points] or [0.02, 0.4]
    wt = np.geomspace(min(all_wt) * 0.75, max(all_wt) * 1.12, 100)
    for i, o in enumerate(objects):
        d, c = o.design, f"C{i % 10}"
        ax.plot(wt, d.kpu * d.alpha * d.K / (2.0 * wt / T), color=c, lw=1.2,
                label=f"{d.obj.name}: zeta_prac")
        fin = [p for p in o.points if math.isfinite(p.zeta_limit)]
        ax.plot([p.omega_n_T for p in fin], [p.zeta_limit for p in fin], "o", color=c,
                mfc="none", label="NCTF limit" if i == 0 else None)
        lin = [p for p in o.points if math.isfinite(p.zeta_linear_macro)]
        ax.plot([p.omega_n_T for p in lin], [p.zeta_linear_macro for p in lin], "+",
                color=c, label="linear limit (macro model)" if i == 0 else None)
        none = [p.omega_n_T for p in o.points if p.status == "no stable zeta"]
        if none:  # drawn along the bottom edge: there is no zeta to plot
            ax.plot(none, [0.03 + 0.03 * (i % 10)] * len(none), "v", color=c,
                    transform=ax.get_xaxis_transform(), label=f"{d.obj.name}: no stable zeta")
    _log_axes(ax, all_wt)
    ax.set_yscale("log")
    ax.set_ylabel("zeta")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=6 if len(objects) > 4 else 7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_gaps(res: StudyResults, path: Path, title: str = "gap between NCTF limit and "
              "zeta_prac") -> None:
    """|zeta_limit - zeta_prac| / zeta_prac over omega_n*T, one panel per case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = sorted({o.design.obj.case for o in res.objects})
    fig, axes = plt.subplots(1, max(len(cases), 1), figsize=(4.0 * max(len(cases), 1), 3.6),
                             sharey=True, squeeze=False)
    for ax, case in zip(axes[0], cases, strict=False):
        objs = [o for o in res.objects if o.design.obj.case == case]
        for i, o in enumerate(objs):
            pts = [p for p in o.points if math.isfinite(p.gap)]
            ax.plot([p.omega_n_T for p in pts], [100.0 * p.gap for p in pts], "o-",
                    color=f"C{i % 10}", ms=4, lw=1.0, label=o.design.obj.name)
        g = mean_gap([p for o in objs for p in o.points])
        ax.axhline(100.0 * g, color="k", lw=0.8, ls="--", label=f"mean {100 * g:.1f}%")
        ax.axhline(100.0 * PAPER_MEAN_GAP[case], color="r", lw=0.8, ls=":",
                   label=f"paper {100 * PAPER_MEAN_GAP[case]:.0f}%")
        _log_axes(ax, [p.omega_n_T for o in objs for p in o.points] or [0.02, 0.4])
        ax.set_title(f"Case {case}", fontsize=9)
        ax.legend(fontsize=6)
    axes[0][0].set_ylabel("gap [%]")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_margins(f: Fig19Result, path: Path) -> None:
    """Fig. 19: 1 um step responses for each margin of safety."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for r in f.responses:
        ax.plot(np.asarray(r.t_s) * 1e3, np.asarray(r.x_m) * 1e6, lw=1.0,
                label=f"margin {r.margin:.0%} (zeta {r.zeta:.2f})"
                      f"{'' if r.good else ', not good'}")
    ax.axhline(f.step_m * 1e6, color="k", lw=0.5)
    calm = [max(r.x_m) for r in f.responses if not r.sustained]
    top = max(calm) if calm else 2 * f.step_m
    ax.set_ylim(-0.1 * f.step_m * 1e6, 1.3 * max(top, f.step_m) * 1e6)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("position [um]")
    ax.set_title(f"Fig. 19: alpha_obj = {f.alpha_obj:g} 1/s, omega_n T = {f.omega_n_T}, "
                 f"1 um steps", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_antiwindup(points: Sequence[tuple[str, AntiwindupPoint]], path: Path,
                    title: str) -> None:
    """Fig. 13 points: time to reach +/-10 nm without / with antiwindup against the
    overshoot without; the points that never reach are drawn on the top edge."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    fin = [(lab, p) for lab, p in points if math.isfinite(p.reach_ratio)]
    never = [(lab, p) for lab, p in points if not math.isfinite(p.reach_ratio)]
    ax.plot([100 * p.overshoot_without for _, p in fin], [p.reach_ratio for _, p in fin],
            "o", mfc="none", label="reaches +/-10 nm without antiwindup")
    if never:
        ax.plot([100 * p.overshoot_without for _, p in never], [0.97] * len(never), "^",
                color="C3", transform=ax.get_xaxis_transform(), label="never reaches")
    ax.axhline(1.0, color="k", lw=0.5)
    ax.plot([9.3], [1.0], "*", color="r", ms=10, label="paper: 9.3%, time unchanged")
    ax.set_xlabel("overshoot without antiwindup [%]")
    ax.set_ylabel("time to reach +/-10 nm, without / with")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
