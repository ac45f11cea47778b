#!/usr/bin/env python3
"""List the experiments in a bag and their metrics, from the bag alone.

    python scripts/bag_experiments.py BAG [--json] [--kind step --kind staircase]

For every run marked in the bag (ExperimentMarker start/stop) it rebuilds the run's
arrays by sample_index and computes the tuner's metrics with the tuner's own functions
(overshoot, time to +/-band, steady-state error and spread for steps; resolution for
staircases; the oscillation verdict for gain trials; alpha and K for open loop), plus
late/missing commands from /stage/timing. It compares them with the live result the
tuner put in the stop marker: "=" means equal bit for bit. Problems with the bag (cut
short, corrupt, no metadata.yaml) are printed first; the readable part is analysed.
Exit code: 0, 1 if any run could not be analysed or differs from its live result,
2 if the bag cannot be read at all.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from nctf_bringup.bag.extract import experiment_table
from nctf_bringup.bag.reader import BagError, BagReader


def _nm(v: object) -> str:
    return "-" if v is None or not isinstance(v, (int, float)) or math.isnan(v) \
        else f"{v * 1e9:.2f}"


def _ms(v: object) -> str:
    return "-" if v is None else f"{float(v) * 1e3:.1f}"


def summary_line(row: dict) -> str:
    """The few numbers a controls engineer reads first, per experiment kind."""
    m = row.get("metrics") or {}
    kind = row["experiment"]
    if kind == "step":
        return (f"step {_nm(m.get('step_m'))} nm: overshoot {m.get('overshoot', 0) * 100:.1f} %"
                f", t(+/-band) {_ms(m.get('settling_time_s'))} ms, ss error "
                f"{_nm(m.get('steady_state_error_m'))} nm, std {_nm(m.get('steady_state_std_m'))}"
                " nm")
    if kind == "staircase":
        return (f"resolved {m.get('fraction_resolved', 0) * 100:.0f} %, smallest "
                f"{_nm(m.get('smallest_resolved_step_m'))} nm")
    if kind in ("ultimate_gain_trial", "stability_trial"):
        p = row["parameters"]
        gain = f"kp {p['kp']}" if "kp" in p else f"zeta {p.get('zeta')}"
        return (f"{gain}: {m.get('reason')}, ptp {_nm(m.get('amplitude_m'))} nm, growth "
                f"{m.get('growth', float('nan')):.2f}")
    if kind == "open_loop":
        return f"alpha {m.get('alpha', float('nan')):.1f} 1/s, K {m.get('K', float('nan')):.4g}"
    return ", ".join(f"{k} {v:.3g}" for k, v in m.items() if isinstance(v, float))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("bag", type=Path)
    ap.add_argument("--json", action="store_true", help="print the full table as JSON")
    ap.add_argument("--kind", action="append", help="only these experiment kinds")
    args = ap.parse_args(argv)
    try:
        bag = BagReader(args.bag)
        rows = experiment_table(bag, args.kind)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    bad = any(r.get("error") or r.get("mismatch") for r in rows)
    if args.json:
        print(json.dumps({"bag": str(args.bag), "problems": bag.problems, "experiments": rows},
                         indent=1, default=str))
        return 1 if bad else 0
    for p in bag.problems:
        print(f"problem: {p}")
    print(f"{'#':>3} {'experiment':<20} {'run_id':<24} {'start s':>9} {'n':>7} "
          f"{'late':>5} {'live':>4}  summary")
    for i, r in enumerate(rows):
        n = r["parameters"].get("n_samples", "")
        late = r.get("late_commands")
        if r.get("error"):
            live, text = "", f"ERROR {r['error']}"
        elif "metrics" not in r:
            live, text = "", "group" + (f" (in {r['parent']})" if r["parent"] else "")
        else:
            live = "" if r["live"] is None else ("!=" if r["mismatch"] else "=")
            text = summary_line(r)
        print(f"{i:>3} {r['experiment']:<20} {r['run_id']:<24} {r['start_s']:>9.4f} {n!s:>7} "
              f"{'-' if late is None else late!s:>5} {live:>4}  {text}")
        for d in r.get("mismatch") or []:
            print(f"      differs from live: {d}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
