#!/usr/bin/env python3
"""Benchmark of the sweep runner: the paper's Section 6 grid on 1 and on 2 workers.

Each run gets its own embedded LocalCluster (127.0.0.1, single-threaded worker
processes), warmed first (every worker imports the cores and steps a plant once, so the
numba functions are loaded), then the whole sweep is timed from the first submission to
the last stored result into a fresh file (``SweepOutcome.wall_time_s``; cluster start-up
excluded, 1.0-1.3 s on a quiet machine). The two runs' results must be equal, field by field, or
the script fails. Per run it prints the summed task time and how busy the workers were
(summed task time / (workers x wall time)). Last line, exactly:

    bench_sweep: 1 worker X.X s, 2 workers Y.Y s, speed-up Z.ZZ, N tasks

    python scripts/bench_sweep.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

from nctf_bringup.sweeps import read_sweep_file, run_sweep, section6_sweep
from nctf_bringup.sweeps.runner import sweep_client
from nctf_controller.studies import StudyConfig


def _warm() -> None:
    """On a worker: import the cores and step a plant (numba functions loaded)."""
    from ballscrew_sim.plant import BallscrewPlant
    from nctf_controller import studies  # noqa: F401

    p = BallscrewPlant(seed=1)
    for _ in range(10):
        p.step(0.0)


def _results(path: Path) -> dict[str, object]:
    _, records = read_sweep_file(path)
    return {r["key"]: (r["status"], r.get("result")) for r in records}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="the quick grid (24 tasks)")
    args = ap.parse_args()
    cfg = StudyConfig().quick() if args.quick else StudyConfig()
    sweep = section6_sweep(cfg)
    times: dict[int, float] = {}
    results = {}
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        for n in (1, 2):
            path = Path(tmp) / f"w{n}.sweep.yaml"
            with sweep_client(workers=n) as client:
                client.run(_warm)
                out = run_sweep(sweep, path, client=client, fresh=True)
            if out.failed or out.not_run:
                raise SystemExit(f"{n} worker(s): {len(out.failed)} task(s) failed")
            times[n] = out.wall_time_s
            results[n] = _results(path)
            busy = sum(r["elapsed_s"] for r in read_sweep_file(path)[1])
            # busy: the tasks' own time over workers x wall time; near 100% means the
            # scheduling keeps the workers fed, and a speed-up short of 2 comes from the
            # tasks running slower (other processes on the cores), not from idle workers
            print(f"{n} worker(s): {out.wall_time_s:.1f} s, {out.computed} tasks, task time "
                  f"{busy:.1f} s, workers busy {busy / (n * out.wall_time_s):.0%} "
                  f"(load average {os.getloadavg()[0]:.2f})", flush=True)
    if results[1] != results[2]:
        differ = [k for k in results[1] if results[1][k] != results[2].get(k)]
        raise SystemExit(f"results differ between 1 and 2 workers: {differ[:5]}")
    print("results equal field by field on 1 and 2 workers")
    print(f"bench_sweep: 1 worker {times[1]:.1f} s, 2 workers {times[2]:.1f} s, "
          f"speed-up {times[1] / times[2]:.2f}, {len(sweep.tasks)} tasks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
