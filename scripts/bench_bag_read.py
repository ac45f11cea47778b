#!/usr/bin/env python3
"""Bag-reading benchmark: the paper table and the figures from one bag, timed.

    source scripts/env.sh && python scripts/bench_bag_read.py [BAG] [--keep DIR]

table: what the main job does after the graph stops (nctf_bringup.paper_report.
summary_from_bag) when the bag holds a run_full_tuning, else the experiment table of
every marked run (nctf_bringup.bag.extract.experiment_table, its bag-reading part);
either way every run's bag metrics must equal its live result. figures:
scripts/bag_figures.py BAG as the main job runs it (a process of its own, so with its
imports). Without BAG it first writes a synthetic bag of the main job's size with the
project's writer (BagWriter, the simulator's hand-packed CDR): 425 000 samples of
/stage/state, /stage/truth, /stage/current_command and /controller/state (1.7 M
messages), TimingStats, and marked step, gain and stability runs whose live results are
the tuner's functions on the written samples. The last line is the result:
`bench_bag_read: N messages, table X.X s, figures Y.Y s` (wall clock; the lines
before it give the CPU seconds too, the steadier number on a shared machine).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

T = 0.2e-3
N_SAMPLES = 425_000
RUN_N = 5_000
MODES = ("idle", "open_loop", "p_nctf", "nctf")


def synthetic_bag(folder: Path) -> Path:
    """Write the synthetic main-job-sized bag described in the module doc."""
    import numpy as np
    import yaml
    from nctf_bringup.bag.extract import Experiment, RunTrace, comparable, run_metrics
    from nctf_bringup.bag.metadata import qos_profile
    from nctf_bringup.bag.writer import BagWriter
    from nctf_common import cdr
    from nctf_msgs.msg import ExperimentMarker, TimingStats
    from rclpy.serialization import serialize_message

    rng = np.random.default_rng(3)
    k = np.arange(N_SAMPLES)
    x = 10e-3 + np.cumsum(rng.normal(0.0, 1e-9, N_SAMPLES))
    x = np.round(x / 1.24e-9) * 1.24e-9
    ref = x + rng.normal(0.0, 5e-9, N_SAMPLES)
    cur = rng.normal(0.0, 0.5, N_SAMPLES)
    cmd = cur + rng.normal(0.0, 0.01, N_SAMPLES)
    kinds = ["step"] * 8 + ["ultimate_gain_trial"] * 4 + ["stability_trial"] * 4
    runs = []
    for i, kind in enumerate(kinds):
        start = 20_000 + i * 25_000
        p = {"start_index": start, "n_samples": RUN_N, "sample_period_s": T}
        if kind == "step":
            h = 10e-9 * (i + 1)
            x[start:start + RUN_N] += h * (1 - np.exp(-np.arange(RUN_N) * T / 5e-3))
            p.update(height_m=h, band_m=10e-9, tag=f"fig15:{i}")
        elif kind == "ultimate_gain_trial":
            p.update(kp=1000.0 * (i + 1), kp_a_s_per_m=1000.0 * (i + 1))
            x[start:start + RUN_N] += 20e-9 * (i - 8) * np.sin(np.arange(RUN_N) * 0.05)
        else:
            p.update(zeta=0.1 * i, omega_n_T=0.01 * i)
        runs.append((kind, f"{kind}-{i}", p))
    fault = np.full(N_SAMPLES, "", dtype=object)
    fault[400_000:401_000] = "end_stop_high"  # latched until a reset, as the sim does
    mode = np.array([MODES[(j // 7_000) % len(MODES)] for j in range(0, N_SAMPLES, 1_000)])
    err = ref - x
    with BagWriter(folder) as w:
        ids = {t: w.add_topic(t, typ) for t, typ in (
            ("/stage/state", "nctf_msgs/msg/StageState"),
            ("/stage/truth", "nctf_msgs/msg/StageTruth"),
            ("/stage/current_command", "nctf_msgs/msg/CurrentCommand"),
            ("/controller/state", "nctf_msgs/msg/ControllerState"),
            ("/stage/timing", "nctf_msgs/msg/TimingStats"))}
        ids["/experiment_markers"] = w.add_topic(
            "/experiment_markers", "nctf_msgs/msg/ExperimentMarker",
            [qos_profile(durability="transient_local", depth=100)])
        marks: dict[int, list[bytes]] = {}
        for kind, run_id, p in runs:
            s, n = p["start_index"], p["n_samples"]
            tr = RunTrace(np.arange(n) * T, x[s:s + n], ref[s:s + n], cmd[s:s + n],
                          cur[s:s + n], err[s:s + n], err[s:s + n], k[s:s + n] % 97 == 0,
                          np.zeros(n, bool), "", T)
            live = run_metrics(Experiment(kind, run_id, p, 0), tr)
            for phase, at in (("start", s), ("stop", s + n - 1)):
                m = ExperimentMarker(experiment=kind, run_id=run_id, phase=phase,
                                     parameters_yaml=yaml.safe_dump(p),
                                     result_yaml=yaml.safe_dump(comparable(live))
                                     if phase == "stop" else "", success=phase == "stop")
                m.header.stamp.sec, m.header.stamp.nanosec = cdr.sec_nsec(at * T)
                marks.setdefault(at, []).append(serialize_message(m))
        xs, rs, cs, ms, es = x.tolist(), ref.tolist(), cur.tolist(), cmd.tolist(), err.tolist()
        zeros = (0.0,) * 10
        for j in range(N_SAMPLES):
            sec, nsec = cdr.sec_nsec(j * T)
            w.write(ids["/stage/state"], cdr.stage_state(
                sec, nsec, j, xs[j], j, cs[j], j % 97 == 0, False, fault[j]))
            w.write(ids["/stage/truth"], cdr.stage_truth(sec, nsec, j, (xs[j],) + zeros[1:],
                                                         "cold"))
            w.write(ids["/stage/current_command"], cdr.current_command(sec, nsec, j, ms[j]))
            w.write(ids["/controller/state"], cdr.controller_state(
                sec, nsec, j, mode[j // 1_000], (rs[j], xs[j], es[j], es[j], es[j]) + zeros[5:],
                False, 1800.0, 2e5))
            if j % 500 == 0:
                ts = TimingStats(time_mode="lockstep", samples=j)
                ts.header.stamp.sec, ts.header.stamp.nanosec = sec, nsec
                w.write(ids["/stage/timing"], serialize_message(ts))
            for data in marks.get(j, ()):
                w.write(ids["/experiment_markers"], data)
    return folder


def time_table(bag: Path) -> tuple[float, float, str]:
    """Wall and CPU seconds for the table from the bag, and what was timed."""
    from nctf_bringup.bag.extract import experiment_table, list_experiments
    from nctf_bringup.bag.reader import BagReader

    tuning = any(e.experiment == "run_full_tuning" for e in list_experiments(BagReader(bag)))
    t0, c0 = time.perf_counter(), time.process_time()
    if tuning:
        from nctf_bringup.paper_report import summary_from_bag

        summary_from_bag(bag)
        what = "summary_from_bag"
    else:
        rows = experiment_table(BagReader(bag))
        bad = [r["run_id"] for r in rows if r.get("error") or r.get("mismatch")]
        if bad:
            raise SystemExit(f"runs not equal to their live result: {bad[:5]}")
        what = f"experiment_table ({len(rows)} runs, all equal to live)"
    return time.perf_counter() - t0, time.process_time() - c0, what


def _children_cpu() -> float:
    import resource

    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def time_figures(bag: Path, out: Path) -> tuple[float, float]:
    """Wall and CPU seconds of scripts/bag_figures.py BAG."""
    t0, c0 = time.perf_counter(), _children_cpu()
    p = subprocess.run([sys.executable, str(REPO / "scripts/bag_figures.py"), str(bag),
                        "--out", str(out)], capture_output=True, text=True, timeout=1800)
    if p.returncode != 0:
        raise SystemExit(f"bag_figures failed:\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    return time.perf_counter() - t0, _children_cpu() - c0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", type=Path, nargs="?", help="bag folder (default: synthetic)")
    ap.add_argument("--keep", type=Path, help="write the synthetic bag here and keep it")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_bag_read_") as tmp:
        bag = args.bag
        if bag is None:
            bag = args.keep or Path(tmp) / "synthetic"
            t0 = time.perf_counter()
            synthetic_bag(bag)
            print(f"wrote {bag} in {time.perf_counter() - t0:.1f} s", flush=True)
        from nctf_bringup.bag.reader import BagReader

        n = sum(t.message_count for t in BagReader(bag).topics.values())
        table, table_cpu, what = time_table(bag)
        print(f"table: {what}: {table:.1f} s ({table_cpu:.1f} s CPU)", flush=True)
        figures, figures_cpu = time_figures(bag, Path(tmp) / "figures")
        print(f"figures: scripts/bag_figures.py: {figures:.1f} s ({figures_cpu:.1f} s CPU)",
              flush=True)
    print(f"bench_bag_read: {n} messages, table {table:.1f} s, figures {figures:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
