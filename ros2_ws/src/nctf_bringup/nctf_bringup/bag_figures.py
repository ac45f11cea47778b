"""Figures of the experiments in a bag, as PNG files, from the bag alone.

    python -m nctf_bringup.bag_figures BAG [--out DIR]
    python scripts/bag_figures.py BAG [--out DIR]      # the same, from the source tree

Writes (each only when the bag holds the runs it needs):
  step_<run_id>.png     step response (nm from the start) with the +/-band, error, and
                        control current (commanded and applied)
  phase_plane.png       error vs error rate of the step runs with the NCT: built from
                        the open-loop run in the bag (the tuner's build_nct), else the
                        NCT rate the controller reported
  ultimate_gain.png     error of the gain trials: the last stable and the first
                        sustained oscillation (the ultimate gain)
  stability_map.png     stability-limit map: every stability trial at (omega_n T, zeta),
                        stable or oscillating, as in the paper's Fig. 9
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from nctf_bringup.bag.extract import (
    ExtractError,
    list_experiments,
    load_samples,
    read_markers_and_samples,
    run_metrics,
    run_trace,
)
from nctf_bringup.bag.reader import BagError, BagReader


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def step_figure(exp, tr, out: Path) -> Path:
    p = exp.parameters
    x0 = tr.position_m[0]
    band = float(p.get("band_m", 10e-9))
    h = float(p["height_m"])
    t_ms = tr.t_s * 1e3
    fig, ax = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax[0].plot(t_ms, (tr.position_m - x0) * 1e9, lw=0.8, label="laser position")
    ax[0].plot(t_ms, (tr.reference_m - x0) * 1e9, "k--", lw=0.8, label="reference")
    for s in (-1, 1):
        ax[0].axhline((h + s * band) * 1e9, color="g", lw=0.5)
    ax[0].set_ylabel("x - x0 (nm)")
    ax[0].legend(loc="lower right")
    ax[1].plot(t_ms, tr.error_m * 1e9, lw=0.8)
    ax[1].axhspan(-band * 1e9, band * 1e9, color="g", alpha=0.15, label="+/- band")
    ax[1].set_ylim(-10 * band * 1e9, 10 * band * 1e9)
    ax[1].set_ylabel("error (nm)")
    ax[1].legend(loc="upper right")
    ax[2].plot(t_ms, tr.command_a, lw=0.8, label="commanded")
    ax[2].plot(t_ms, tr.current_a, lw=0.8, label="applied")
    ax[2].set_ylabel("current (A)")
    ax[2].set_xlabel("time from the step (ms)")
    ax[2].legend(loc="upper right")
    fig.suptitle(f"step {h * 1e9:.0f} nm, run {exp.run_id}")
    return _save(fig, out / f"step_{exp.run_id}.png")


def phase_plane(steps, nct, out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 5))
    for exp, tr in steps:
        ax.plot(tr.error_m * 1e6, tr.error_rate_m_s * 1e3, lw=0.7, label=f"step {exp.run_id}")
    if nct is not None:
        emax = max(float(np.max(np.abs(tr.error_m))) for _e, tr in steps)
        e = np.linspace(-emax, emax, 801)
        ax.plot(e * 1e6, nct.rate_array(e) * 1e3, "k", lw=1.2, label="NCT (open-loop run)")
    else:
        for _exp, tr in steps:
            ax.plot(tr.error_m * 1e6, tr.nct_rate_m_s * 1e3, "k.", ms=1)
        ax.plot([], [], "k.", label="NCT rate reported by the controller")
    ax.set_xlabel("error e (um)")
    ax.set_ylabel("error rate de/dt (mm/s)")
    ax.axhline(0, color="0.7", lw=0.5)
    ax.axvline(0, color="0.7", lw=0.5)
    ax.legend(fontsize=8)
    ax.set_title("phase plane")
    return _save(fig, out / "phase_plane.png")


def ultimate_gain(trials, out: Path) -> Path:
    stable = [t for t in trials if not t[2]["sustained"]]
    bad = [t for t in trials if t[2]["sustained"]]
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for label, group in (("stable", stable), ("sustained", bad)):
        if group:
            exp, tr, v = max(group, key=lambda g: float(g[0].parameters.get("kp", 0)))
            if label == "sustained":
                exp, tr, v = min(group, key=lambda g: float(g[0].parameters.get("kp", 0)))
            ax.plot(tr.t_s * 1e3, tr.error_m * 1e9, lw=0.7,
                    label=f"kp {exp.parameters.get('kp')} A s/m: {v['reason']}")
    ax.set_xlabel("time (ms)")
    ax.set_ylabel("error (nm)")
    ax.legend(fontsize=8)
    ax.set_title("ultimate-gain search (P-only NCTF)")
    return _save(fig, out / "ultimate_gain.png")


def stability_map(points, out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6, 5))
    for sustained, marker, label in ((False, "o", "stable"), (True, "x", "oscillating")):
        pts = [(w, z) for w, z, s in points if s == sustained]
        if pts:
            w, z = zip(*pts, strict=True)
            ax.scatter(w, z, marker=marker, label=label)
    ax.set_xlabel("omega_n T")
    ax.set_ylabel("zeta")
    ax.set_yscale("log")
    ax.legend()
    ax.set_title("NCTF stability-limit trials")
    return _save(fig, out / "stability_map.png")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", type=Path)
    ap.add_argument("--out", type=Path, default=None, help="folder (default BAG/figures)")
    args = ap.parse_args(argv)
    out = args.out or args.bag / "figures"
    out.mkdir(parents=True, exist_ok=True)
    try:
        bag = BagReader(args.bag)
        cols = read_markers_and_samples(bag)
        exps = [e for e in list_experiments(bag, cols) if e.is_run]
        samples = load_samples(bag, cols)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    for p in bag.problems:
        print(f"problem: {p}")
    traces, failed = [], 0
    for e in exps:
        try:
            traces.append((e, run_trace(samples, e)))
        except ExtractError as exc:
            print(f"skipped {e.experiment} {e.run_id}: {exc}")
            failed += 1
    written = []
    steps = [(e, t) for e, t in traces if e.experiment == "step"]
    for e, t in steps:
        written.append(step_figure(e, t, out))
    nct = None
    for e, t in traces:
        if e.experiment == "open_loop":
            from nctf_controller import experiments as ex
            from nctf_controller.nct import build_nct

            nct = build_nct(t.t_s, t.position_m, ex.smoothed_velocity(t.position_m,
                            t.sample_period_s), t.command_a,
                            join_factor=float(e.parameters.get("join_factor", 1.0))).nct
    if steps:
        written.append(phase_plane(steps, nct, out))
    trials = [(e, t, run_metrics(e, t)) for e, t in traces
              if e.experiment == "ultimate_gain_trial"]
    if trials:
        written.append(ultimate_gain(trials, out))
    points = []
    for e, t in traces:
        if e.experiment == "stability_trial" and "zeta" in e.parameters:
            v = run_metrics(e, t)
            points.append((float(e.parameters.get("omega_n_T", np.nan)),
                           float(e.parameters["zeta"]), bool(v["sustained"])))
    if points:
        written.append(stability_map(points, out))
    for w in written:
        print(f"wrote {w}")
    if not written:
        print("no run in the bag has a figure")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
