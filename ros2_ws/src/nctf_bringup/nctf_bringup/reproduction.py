"""The main job: reproduce Maeda & Sato (2008) on the emulated stage, through ROS 2.

1. Brings up the graph (simulator, controller, tuner, recorder) in lockstep on a free
   private domain, localhost only.
2. Calls the tuner's full-tuning service: open loop -> NCT, alpha, K -> KPu ->
   compensators A, B, C at the 60% margin -> Fig. 9 stability limits -> Fig. 11 10 nm
   steps -> Fig. 13 antiwindup on/off -> Fig. 15 step series -> Fig. 16 staircases cold
   and after the warm-up; the tuner records it all to an MCAP bag. Progress is printed.
3. Stops the graph, then computes the paper table from the bag alone, draws the figures
   from the bag, runs the Section 6 studies offline as a sweep on a Dask LocalCluster
   (nctf_bringup.sweeps, one worker per core) and writes report/report.md and
   report.html, with the sweep's stability maps and gap figure.
`--quick` runs the same pipeline with a reduced step series, Fig. 9 grid, warm-up and
Section 6 grid (the test suite uses it).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from nctf_controller.paper_table import format_table, paper_table
from nctf_controller.procedure import ProcedureConfig
from nctf_msgs.msg import Progress
from nctf_msgs.srv import RunFullTuning

from nctf_bringup.client import GraphClient
from nctf_bringup.graph import REPO, Graph
from nctf_bringup.paper_report import summary_from_bag, write_report


def say(t0: float, msg: str) -> None:
    print(f"[{time.monotonic() - t0:6.1f} s] {msg}", flush=True)


def tuning_request(quick: bool) -> RunFullTuning.Request:
    cfg = ProcedureConfig().quick() if quick else ProcedureConfig()
    return RunFullTuning.Request(
        check_stability_limit=True, run_steps=True, run_resolution_test=True,
        step_heights_m=list(cfg.step_heights_m),
        stability_omega_n_t=list(cfg.fig9_omega_n_T),
        warm_up_duration_s=cfg.warm_up_duration_s,
    )


def run_graph(out: Path, seed: int, quick: bool, t0: float) -> tuple[Path, RunFullTuning.Response]:
    bags = out / "bags"
    params = out / "tuner_params.yaml"
    params.write_text(
        "nctf_tuner:\n  ros__parameters:\n    record: true\n"
        f"    bag_dir: '{bags}'\n    results_dir: '{out / 'results'}'\n")
    with Graph("auto", nodes=("stage", "tuner"), record=True,
               time_mode="lockstep", seed=seed, params_files=[params],
               run_dir=out / "logs", log=lambda line: say(t0, line)) as g:
        say(t0, f"graph up on ROS_DOMAIN_ID={g.domain}; running the full tuning")
        client = GraphClient(g.domain)
        client.subscribe(Progress, "tuner/progress",
                         lambda m: say(t0, f"  [{m.experiment} {m.fraction * 100:3.0f}%] "
                                           f"{m.message}"), 100)
        try:
            res = client.call(RunFullTuning, "tuner/run_full_tuning", tuning_request(quick),
                              timeout_s=3600.0)
        finally:
            client.close()
    say(t0, "graph stopped")
    if not res.success:
        raise SystemExit(f"full tuning failed: {res.message} (logs in {out / 'logs'})")
    found = sorted(bags.glob("*run_full_tuning*"))
    if not found:
        raise SystemExit(f"no bag was recorded under {bags}")
    return found[-1], res


def run_module(args: list[str], t0: float, what: str) -> str:
    """`python -m args...` in a process of its own (matplotlib, a Dask cluster); its
    stdout."""
    say(t0, what)
    p = subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                       timeout=1800, env=os.environ.copy())
    if p.returncode != 0:
        raise SystemExit(f"{what} failed:\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    return p.stdout


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="reduced series (same pipeline)")
    ap.add_argument("--out", type=Path, default=REPO / "report", help="report folder")
    ap.add_argument("--seed", type=int, default=1, help="laser noise seed")
    ap.add_argument("--workers", type=int, default=None,
                    help="Dask workers for Section 6 (default: one per core)")
    ap.add_argument("--scheduler", metavar="tcp://HOST:PORT",
                    help="run Section 6 on an existing Dask cluster instead")
    args = ap.parse_args(argv)
    t0 = time.monotonic()
    out = args.out.resolve()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)

    bag, live = run_graph(out, args.seed, args.quick, t0)
    say(t0, f"bag {bag.relative_to(out)}; tuner: {live.message}")
    say(t0, "paper table from the bag")
    summary, rows = summary_from_bag(bag)
    table = paper_table(summary)
    run_module(["nctf_bringup.bag_figures", str(bag), "--out", str(out / "figures")],
               t0, "figures from the bag")
    where = (["--scheduler", args.scheduler] if args.scheduler else
             ["--workers", str(args.workers)] if args.workers else [])
    s6 = run_module(["nctf_bringup.sweeps.cli", "section6", "--out", str(out / "section6"),
                     *where] + (["--quick"] if args.quick else []),
                    t0, "Section 6 studies (offline sweep on Dask)")
    elapsed = time.monotonic() - t0
    figures = sorted((out / "figures").glob("*.png")) + sorted((out / "section6").glob("*.png"))
    sections = {
        "Design found through the graph": (
            f"alpha = {summary.alpha:.1f} 1/s, K = {summary.K * 1e3:.2f} mm/(A s), "
            f"KPu = {summary.kpu / 1e3:.3f} A s/mm; compensator {live.chosen_compensator}: "
            f"KP = {live.kp_a_s_per_m / 1e3:.3f} A s/mm, KI = {live.ki_a_per_m / 1e3:.1f} A/mm"
            f"\n{len(rows)} marked experiments in the bag ({bag.name})."),
        "Section 6 studies (offline sweep on Dask)": s6.strip(),
        "How this was made": (
            f"`./scripts/reproduce.sh{' --quick' if args.quick else ''}` "
            f"(seed {args.seed}) in {elapsed:.0f} s on this machine."),
    }
    md, _ = write_report(out, table, sections, figures)
    print()
    print(format_table(table))
    print(f"\n{sum(r.meets for r in table)}/{len(table)} claims met; report {md}")
    say(t0, f"done in {elapsed:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
