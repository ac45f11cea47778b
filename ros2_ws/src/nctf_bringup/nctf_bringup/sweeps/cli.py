"""`sweep`: the sweep runner's command line: run a sweep, print its summary, draw its
figures. Also `ros2 run nctf_bringup sweep`, `python -m nctf_bringup.sweeps.cli` and
`python scripts/sweep.py`.

    sweep section6 [--quick]         the paper's Section 6 (Cases 1-3, Fig. 19)
    sweep fig9                       Fig. 9 stability limits of the Table 1 stage
    sweep fig13 [--grid]             Fig. 13 one-change cases, or the 6 x 6 grid
    sweep grid FILE.yaml             a user grid (docs/sweeps.md)

Common options: ``--out DIR`` (results file ``DIR/<sweep>.sweep.yaml`` and the
figures; default ``sweep_results/``), ``--workers N`` (embedded LocalCluster, default
one per core), ``--scheduler tcp://HOST:PORT`` (an existing Dask cluster), ``--fresh``
(ignore a stored file), ``--seed N``. Rerunning the same command after an interruption
resumes: stored results are kept, failed and missing tasks run. Exit 1 if a task failed
(its parameters and error are printed; the others' results are stored).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import yaml
from nctf_controller.studies import StudyConfig, format_summary, results_to_dict, summary_rows

from .maps import (
    margins_by_object,
    plot_antiwindup,
    plot_gaps,
    plot_map,
    plot_margins,
    study_results,
)
from .runner import ProgressBar, SweepOutcome, run_sweep
from .tasks import Sweep, antiwindup_sweep, fig9_sweep, grid_sweep, section6_sweep

CASE_FIGURES = {1: ("fig18_case1.png", "Fig. 18 (Case 1): friction-free linear object"),
                2: ("fig20_case2.png", "Fig. 20 (Case 2): Coulomb friction Tfmax"),
                3: ("fig21_case3.png", "Fig. 21 (Case 3): NCT inclination alpha_c")}


def build_sweep(args: argparse.Namespace) -> Sweep:
    """The sweep named on the command line."""
    cfg = StudyConfig(seed=args.seed)
    if args.what == "section6":
        return section6_sweep(cfg.quick() if args.quick else cfg)
    if args.what == "fig9":
        if args.quick:
            return fig9_sweep(cfg, omega_n_T=(0.02, 0.1, 0.3))
        return fig9_sweep(cfg)
    if args.what == "fig13":
        return antiwindup_sweep(grid=args.grid, seed=args.seed)
    if args.file is None:
        raise SystemExit("sweep grid needs a YAML file")
    spec = yaml.safe_load(Path(args.file).read_text())
    if not isinstance(spec, dict):
        raise SystemExit(f"{args.file}: expected a YAML mapping")
    return grid_sweep(spec, name=Path(args.file).stem)


def report_failures(out: SweepOutcome) -> None:
    """Each failed task with its parameters and error, and what it kept from running."""
    for r in out.failed:
        print(f"FAILED {r['key']}\n  params: {json.dumps(r['params'])}\n  {r['error']}",
              file=sys.stderr)
    if out.not_run:
        print(f"{len(out.not_run)} task(s) not run because a task they need failed",
              file=sys.stderr)


def report_stability(sweep: Sweep, out: SweepOutcome, folder: Path) -> list[Path]:
    """Summary table and Fig. 19 table on stdout; results.json and the maps in folder."""
    res = study_results(sweep, out.values, out.workers, out.wall_time_s)
    print(format_summary(summary_rows(res)))
    f19 = res.fig19
    if f19 is not None and f19.responses:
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
    elif sweep.meta.get("fig19_object") is None:
        for name, resp in margins_by_object(sweep, out.values).items():
            goods = ", ".join(f"{r.margin:.0%} {'good' if r.good else 'not good'}"
                              for r in resp)
            print(f"margins, {name}: {goods}")
    written = []
    data = results_to_dict(res)
    (folder / "results.json").write_text(json.dumps(data, indent=1))
    written.append(folder / "results.json")
    cases = sorted({o.design.obj.case for o in res.objects})
    for case in cases:
        objs = [o for o in res.objects if o.design.obj.case == case]
        if sweep.name == "section6":
            name, title = CASE_FIGURES[case]
        else:
            name, title = f"{sweep.name}_case{case}_map.png", f"{sweep.name}: Case {case} objects"
        plot_map(objs, res.sample_period_s, folder / name, title)
        written.append(folder / name)
    if res.objects:
        gaps = folder / f"{sweep.name}_gaps.png"
        plot_gaps(res, gaps, f"{sweep.name}: gap between the NCTF limit and zeta_prac")
        written.append(gaps)
    if f19 is not None and f19.responses:
        plot_margins(f19, folder / "fig19_margins.png")
        written.append(folder / "fig19_margins.png")
    return written


def _ms(t: float | None) -> str:
    return "never" if t is None else f"{t * 1e3:.0f}"


GRID_OVERSHOOT = 0.05
"""The Fig. 13 grid's summary looks at the points overshooting at least this much."""


def report_antiwindup(sweep: Sweep, out: SweepOutcome, folder: Path) -> list[Path]:
    """The Fig. 13 table (task order) on stdout and the ratio-vs-overshoot figure."""
    print(f"{'case':34s} {'NCT max':>9s} {'overshoot':>10s} {'reach':>7s} "
          f"{'overshoot':>10s} {'reach':>7s} {'reach':>7s}")
    print(f"{'':34s} {'[mm/s]':>9s} {'no AW':>10s} {'[ms]':>7s} {'AW':>10s} {'[ms]':>7s} "
          f"{'ratio':>7s}")
    points = []
    for t in sweep.tasks:
        if t.key not in out.values:
            continue
        p = out.values[t.key]
        label = t.params["label"] + (f" seed {t.params['seed']}" if t.params["seed"] != 1
                                     else "")
        points.append((label, p))
        ratio = p.reach_ratio
        print(f"{label:34s} {p.nct_rate_max_m_s * 1e3:9.1f} {p.overshoot_without * 100:9.2f}% "
              f"{_ms(p.reach_without_s):>7s} {p.overshoot_with * 100:9.4f}% "
              f"{_ms(p.reach_with_s):>7s} {'-' if math.isinf(ratio) else f'{ratio:.2f}':>7s}")
    big = [p.reach_ratio for _, p in points if p.overshoot_without >= GRID_OVERSHOOT]
    print(f"\n{len(big)} of {len(points)} cases overshoot {GRID_OVERSHOOT:.0%} or more without "
          f"antiwindup; {sum(math.isfinite(r) for r in big)} of them reach +/-10 nm, smallest "
          f"time ratio {min(big, default=math.nan):.2f}")
    print("the paper: 9.3% / under 0.01%, time to reach +/-10 nm unchanged")
    fig = folder / f"{sweep.name}.png"
    if points:
        plot_antiwindup(points, fig, f"{sweep.name}: Fig. 13 20 mm step, {len(points)} points")
        return [fig]
    return []


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="sweep", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("section6", "fig9", "fig13", "grid"))
    ap.add_argument("file", nargs="?", help="the grid's YAML file (grid only)")
    add_run_options(ap)
    ap.add_argument("--quick", action="store_true",
                    help="section6, fig9: fewer objects and points, same code path")
    ap.add_argument("--grid", action="store_true", help="fig13: the 6 x 6 grid")
    return ap


def add_run_options(ap: argparse.ArgumentParser, default_out: Path | None = None) -> None:
    ap.add_argument("--out", type=Path, default=default_out or Path("sweep_results"),
                    help="folder of the results file and figures (default %(default)s)")
    ap.add_argument("--workers", type=int, default=None,
                    help="worker processes of the embedded LocalCluster (default: cores)")
    ap.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                    help="use an existing Dask scheduler instead of a LocalCluster")
    ap.add_argument("--fresh", action="store_true", help="ignore a stored results file")
    ap.add_argument("--seed", type=int, default=1, help="laser noise seed")


def run(sweep: Sweep, args: argparse.Namespace) -> tuple[int, SweepOutcome | None, list[Path]]:
    """Run (or resume) ``sweep`` as the options say; report it. Returns (exit code,
    outcome, files written)."""
    if args.workers is not None and args.workers < 1:
        raise SystemExit("--workers must be >= 1")
    if args.workers is not None and args.scheduler:
        raise SystemExit("--workers is for the embedded LocalCluster, not with --scheduler")
    folder = Path(args.out)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{sweep.name}.sweep.yaml"
    try:
        out = run_sweep(sweep, path, scheduler=args.scheduler, workers=args.workers,
                        progress=ProgressBar(), fresh=args.fresh)
    except KeyboardInterrupt:
        print(f"\ninterrupted; what finished is in {path}; the same command resumes",
              file=sys.stderr)
        return 130, None, []
    report_failures(out)
    if sweep.study == "stability":
        written = report_stability(sweep, out, folder)
    else:
        written = report_antiwindup(sweep, out, folder)
    written.insert(0, path)
    for p in written:
        print(f"wrote {p}")
    print(f"\n{out.wall_time_s:.1f} s wall time with {out.workers} worker(s): "
          f"{out.computed} task(s) run, {out.reused} reused from {path.name}, "
          f"{len(out.failed)} failed, {len(out.not_run)} not run")
    return (1 if out.failed or out.not_run else 0), out, written


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.what != "grid" and args.file is not None:
        raise SystemExit(f"{args.what} takes no file")
    code, _, _ = run(build_sweep(args), args)
    return code


if __name__ == "__main__":
    sys.exit(main())
