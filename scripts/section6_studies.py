#!/usr/bin/env python3
"""The paper's Section 6 studies (Figs. 17-21) as an offline batch on the plant cores.

Maeda & Sato, Precision Engineering 32 (2008) 309-318, Section 6: zeta_prac (Eq. 4)
against the NCTF stability limit for a friction-free linear object with four dampings
(Case 1, Fig. 18), the Fig. 2b plant with four Coulomb frictions (Case 2, Fig. 20) and
the calibrated stage with four NCT inclinations (Case 3, Fig. 21); Fig. 19's 1 um steps
at several margins of safety. The logic is nctf_bringup.studies; this script runs it
over `--jobs` worker processes with a progress bar on stderr, prints the summary table
and, with `--out DIR`, writes results.json (and results.yaml if PyYAML is installed)
and the PNG figures. `--quick` runs the same code on fewer objects and points.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
for pkg in ("ballscrew_sim", "nctf_controller", "nctf_bringup"):
    sys.path.insert(0, str(ROOT / "ros2_ws/src" / pkg))

import numpy as np  # noqa: E402
from nctf_bringup.studies import (  # noqa: E402
    StudyConfig,
    StudyResults,
    format_summary,
    results_to_dict,
    run_studies,
    summary_rows,
)

FIGURES = {1: ("fig18_case1.png", "Fig. 18 (Case 1): friction-free linear object"),
           2: ("fig20_case2.png", "Fig. 20 (Case 2): Coulomb friction Tfmax"),
           3: ("fig21_case3.png", "Fig. 21 (Case 3): NCT inclination alpha_c")}


class ProgressBar:
    """A text progress bar with ETA on stderr (redrawn in place on a terminal)."""

    def __init__(self, width: int = 30) -> None:
        self.width = width
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()

    def __call__(self, done: int, total: int, label: str) -> None:
        elapsed = time.perf_counter() - self.t0
        frac = done / total
        eta = elapsed / done * (total - done) if done else math.nan
        fill = round(self.width * frac)
        line = (f"[{'#' * fill}{'.' * (self.width - fill)}] {done}/{total} {frac:4.0%} "
                f"{elapsed:6.1f} s, ETA {eta:5.1f} s  {label}")
        if self.tty:
            sys.stderr.write("\r\033[K" + line + ("\n" if done == total else ""))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()


def plot_case(res: StudyResults, case: int, path: Path, title: str) -> None:
    """zeta_prac curves (lines) against NCTF limits (markers), as Figs. 18, 20, 21."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import NullFormatter, ScalarFormatter

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    T = res.sample_period_s
    wt = np.geomspace(0.015, 0.45, 100)
    objs = [o for o in res.objects if o.design.obj.case == case]
    for i, o in enumerate(objs):
        d, c = o.design, f"C{i}"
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
            ax.plot(none, [0.03 + 0.03 * i] * len(none), "v", color=c,
                    transform=ax.get_xaxis_transform(), label=f"{d.obj.name}: no stable zeta")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks([0.02, 0.05, 0.1, 0.2, 0.3, 0.4])
    ax.xaxis.set_major_formatter(ScalarFormatter())
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("omega_n T [rad]")
    ax.set_ylabel("zeta")
    ax.set_title(title, fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_fig19(res: StudyResults, path: Path) -> None:
    """Fig. 19: 1 um step responses for each margin of safety."""
    import matplotlib.pyplot as plt

    f = res.fig19
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for r in f.responses:
        ax.plot(np.asarray(r.t_s) * 1e3, np.asarray(r.x_m) * 1e6, lw=1.0,
                label=f"margin {r.margin:.0%} (zeta {r.zeta:.2f})"
                      f"{'' if r.good else ', not good'}")
    ax.axhline(f.step_m * 1e6, color="k", lw=0.5)
    top = max(max(r.x_m) for r in f.responses if not r.sustained) if any(
        not r.sustained for r in f.responses) else 2 * f.step_m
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


def write_outputs(res: StudyResults, out: Path) -> list[Path]:
    """results.json (+ results.yaml if PyYAML is there) and the PNG figures."""
    out.mkdir(parents=True, exist_ok=True)
    data = results_to_dict(res)
    written = [out / "results.json"]
    written[0].write_text(json.dumps(data, indent=1))
    try:
        import yaml
    except ImportError:
        pass
    else:
        (out / "results.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
        written.append(out / "results.yaml")
    import matplotlib

    matplotlib.use("Agg")
    for case, (name, title) in FIGURES.items():
        if any(o.design.obj.case == case for o in res.objects):
            plot_case(res, case, out / name, title)
            written.append(out / name)
    plot_fig19(res, out / "fig19_margins.png")
    written.append(out / "fig19_margins.png")
    return written


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="two objects per case, two omega_n T points (same code path)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--out", type=Path, help="directory for results and figures")
    ap.add_argument("--seed", type=int, default=1, help="laser noise seed")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error("--jobs must be >= 1")
    cfg = StudyConfig(seed=args.seed)
    if args.quick:
        cfg = cfg.quick()
    res = run_studies(cfg, jobs=args.jobs, progress=ProgressBar())
    print(format_summary(summary_rows(res)))
    f19 = res.fig19
    print(f"\nFig. 19 (alpha_obj = {f19.alpha_obj:g} 1/s, omega_n T = {f19.omega_n_T}, "
          f"1 um steps, zeta_prac = {f19.zeta_prac:.3f}):")
    print("| margin | zeta | overshoot | settling (10 nm) | good |")
    print("| --- | --- | --- | --- | --- |")
    for r in f19.responses:
        settle = "never" if r.settling_time_s is None else f"{r.settling_time_s * 1e3:.1f} ms"
        print(f"| {r.margin:.0%} | {r.zeta:.3f} | {r.overshoot * 100:.1f}% "
              f"({r.overshoot_m * 1e9:.1f} nm) | {settle} | {'yes' if r.good else 'no'} |")
    good = f19.good_from_margin
    print(f"good from a margin of {'none' if good is None else f'{good:.0%}'} "
          f"(paper: at least 30%)")
    if args.out is not None:
        for p in write_outputs(res, args.out):
            print(f"wrote {p}")
    print(f"\n{res.wall_time_s:.1f} s wall time with {res.jobs} job(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
