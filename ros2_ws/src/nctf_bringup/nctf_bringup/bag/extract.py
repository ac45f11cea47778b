"""Experiments and their metrics from a bag alone; no rclpy.

The tuner marks each run with an ExperimentMarker pair (phase "start"/"stop", one
run_id) whose parameters_yaml holds start_index (stage sample_index of the run's first
sample) and n_samples. A run's trace is rebuilt by sample_index exactly as the tuner
builds it live: sample k = 0..n-1 has t_s = k*T, position_m = StageState.position_m of
sample start_index+k, reference_m = ControllerState.reference_m, command_a =
CurrentCommand.current_a, current_a = StageState.current_a. The metrics then come from
the same functions the tuner calls (nctf_controller.metrics / .experiments / .nct), so
a bag's metrics equal the live ones bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field, is_dataclass
from typing import Any

import numpy as np
import yaml

from .columns import Columns, read_columns
from .reader import BagError, BagReader, MissingTopicError

__all__ = [
    "CONTROLLER_TOPIC", "COMMAND_TOPIC", "MARKER_TOPIC", "STATE_TOPIC", "TIMING_TOPIC",
    "Experiment", "ExtractError", "RunTrace", "Samples", "comparable", "compare_live",
    "SAMPLE_FIELDS", "list_experiments", "load_samples", "read_markers_and_samples",
    "run_metrics", "run_trace",
]

STATE_TOPIC = "/stage/state"
CONTROLLER_TOPIC = "/controller/state"
COMMAND_TOPIC = "/stage/current_command"
MARKER_TOPIC = "/experiment_markers"
TIMING_TOPIC = "/stage/timing"
RUN_KINDS = ("open_loop", "ultimate_gain_trial", "stability_trial", "step", "staircase",
             "warm_up")
GROUP_KINDS = ("full_tuning", "ultimate_gain", "stability_limit")


class ExtractError(BagError):
    """An experiment cannot be rebuilt from the bag; the message says what is missing."""


@dataclass
class Experiment:
    """One marked experiment (a run, or a group of runs)."""

    experiment: str
    run_id: str
    parameters: dict[str, Any]
    start_ns: int
    stop_ns: int | None = None
    result: dict[str, Any] | None = None
    success: bool | None = None
    parent: str | None = None
    """run_id of the innermost group that encloses it."""

    @property
    def is_run(self) -> bool:
        return "start_index" in self.parameters and "n_samples" in self.parameters

    @property
    def start_index(self) -> int:
        return int(self.parameters["start_index"])

    @property
    def n_samples(self) -> int:
        return int(self.parameters["n_samples"])


def _yaml_map(text: str, what: str) -> dict[str, Any]:
    if not text:
        return {}
    try:
        val = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ExtractError(f"{what} is not valid YAML: {exc}") from None
    if val is None:
        return {}
    if not isinstance(val, dict):
        raise ExtractError(f"{what} is not a YAML mapping: {text[:80]!r}")
    return val


_STAMP = ["header.stamp.sec", "header.stamp.nanosec"]
SAMPLE_FIELDS: dict[str, list[str]] = {
    STATE_TOPIC: ["sample_index", "position_m", "current_a", "amplifier_saturated", "fault",
                  *_STAMP],
    CONTROLLER_TOPIC: ["sample_index", "reference_m", "error_m", "error_rate_m_s",
                       "nct_rate_m_s", "integrator_frozen"],
    COMMAND_TOPIC: ["sample_index", "current_a"],
    TIMING_TOPIC: ["late_commands", "missing_commands", *_STAMP],
}
"""The fields load_samples uses, per topic (bag.columns.read_columns)."""


def read_markers_and_samples(bag: BagReader) -> dict[str, Columns]:
    """The markers and the SAMPLE_FIELDS in one pass over the bag: the markers are spread
    over its chunks, so reading them apart would decompress most chunks twice. Pass the
    result to list_experiments and load_samples."""
    bag.require([MARKER_TOPIC])
    return read_columns(bag, {MARKER_TOPIC: None, **SAMPLE_FIELDS})


def list_experiments(bag: BagReader, cols: Mapping[str, Columns] | None = None
                     ) -> list[Experiment]:
    """Marked experiments in start order; a start without a stop has stop_ns None.
    ``cols``: from read_markers_and_samples (else the markers are read here)."""
    bag.require([MARKER_TOPIC])
    runs: dict[str, Experiment] = {}
    markers = (cols or read_columns(bag, {MARKER_TOPIC: None}))[MARKER_TOPIC]
    stamps = markers.stamp_ns().tolist()
    names = ("experiment", "run_id", "phase", "parameters_yaml", "result_yaml", "success")
    for stamp, *fields in zip(stamps, *(markers[n].tolist() for n in names), strict=True):
        experiment, run_id, phase, parameters_yaml, result_yaml, success = fields
        if phase == "start":
            if run_id in runs:
                continue  # a transient_local marker seen twice (re-subscription)
            params = _yaml_map(parameters_yaml, f"parameters_yaml of run {run_id}")
            runs[run_id] = Experiment(experiment, run_id, params, stamp)
        elif phase == "stop":
            exp = runs.get(run_id)
            if exp is None:
                exp = runs[run_id] = Experiment(experiment, run_id, {}, stamp)
                bag.problems.append(f"stop marker of run {run_id} ({experiment}) has "
                                    "no start marker in the bag")
            exp.stop_ns = stamp
            exp.result = _yaml_map(result_yaml, f"result_yaml of run {run_id}")
            exp.success = bool(success)
    out = sorted(runs.values(), key=lambda e: e.start_ns)
    groups = [e for e in out if not e.is_run]
    for e in out:
        best = None
        for g in groups:
            if g is e or g.start_ns > e.start_ns:
                continue
            if (g.stop_ns is None or e.start_ns <= g.stop_ns) and \
                    (best is None or g.start_ns >= best.start_ns):
                best = g
        e.parent = best.run_id if best is not None else None
    return out


@dataclass
class Samples:
    """Per-sample columns of the 5 kHz topics, each sorted by sample_index."""

    state_index: np.ndarray
    position_m: np.ndarray
    current_a: np.ndarray
    saturated: np.ndarray
    fault: list[str]
    state_stamp_ns: np.ndarray
    ctrl_index: np.ndarray
    reference_m: np.ndarray
    error_m: np.ndarray
    error_rate_m_s: np.ndarray
    nct_rate_m_s: np.ndarray
    frozen: np.ndarray
    cmd_index: np.ndarray
    command_a: np.ndarray
    timing: list[tuple[int, int, int]] = field(default_factory=list)
    """(stamp ns, late_commands, missing_commands) of each TimingStats."""

    def sample_period_s(self) -> float:
        """T from the stage stamps (header.stamp = sample_index * T), as ns / 1e9."""
        idx, st = self.state_index, self.state_stamp_ns
        if idx.size < 2:
            raise ExtractError("fewer than 2 stage samples: cannot infer the sample period")
        d_ns = np.diff(st) // np.maximum(np.diff(idx), 1)
        return float(np.median(d_ns)) / 1e9


def _sorted_unique(index: np.ndarray, *cols: np.ndarray) -> tuple[np.ndarray, ...]:
    idx = index.astype(np.int64)
    order = np.argsort(idx, kind="stable")
    idx = idx[order]
    keep = np.ones(idx.size, dtype=bool)
    keep[1:] = idx[1:] != idx[:-1]  # a duplicate sample keeps its first copy
    sel = order[keep]
    return (idx[keep], *(c[sel] for c in cols))


def _column(cols: Columns, name: str, dtype: Any, default: Any = 0) -> np.ndarray:
    """A field as ``dtype``; ``default`` for a bag whose definition lacks it."""
    if name in cols:
        return cols[name].astype(dtype)
    return np.full(len(cols), default, dtype=dtype)


def load_samples(bag: BagReader, cols: Mapping[str, Columns] | None = None) -> Samples:
    """Decode the stage state, controller state, command and timing streams once, all
    messages of a topic at once (bag.columns). ``cols``: from read_markers_and_samples
    (else the streams are read here)."""
    bag.require([STATE_TOPIC])
    if cols is None:
        cols = read_columns(bag, SAMPLE_FIELDS)
    s, c, k, t = (cols[x] for x in (STATE_TOPIC, CONTROLLER_TOPIC, COMMAND_TOPIC,
                                    TIMING_TOPIC))
    si, sx, sc, ssat, sf, st = _sorted_unique(
        _column(s, "sample_index", np.int64), _column(s, "position_m", float),
        _column(s, "current_a", float), _column(s, "amplifier_saturated", bool),
        _column(s, "fault", object, ""), s.stamp_ns() if len(s) else np.zeros(0, np.int64))
    ci, cr, ce, cde, cn, cfz = _sorted_unique(
        _column(c, "sample_index", np.int64), _column(c, "reference_m", float),
        _column(c, "error_m", float), _column(c, "error_rate_m_s", float),
        _column(c, "nct_rate_m_s", float), _column(c, "integrator_frozen", bool))
    ki, ku = _sorted_unique(_column(k, "sample_index", np.int64),
                            _column(k, "current_a", float))
    timing = sorted(zip(t.stamp_ns().tolist(), t["late_commands"].tolist(),
                        t["missing_commands"].tolist(), strict=True)) if len(t) else []
    return Samples(si, sx, sc, ssat, sf.tolist(), st, ci, cr, ce, cde, cn, cfz,
                   ki, ku, timing)


@dataclass
class RunTrace:
    """A run's signals by sample k = 0..n-1, as the tuner has them live (SI units)."""

    t_s: np.ndarray
    position_m: np.ndarray
    reference_m: np.ndarray
    command_a: np.ndarray
    current_a: np.ndarray
    error_rate_m_s: np.ndarray
    nct_rate_m_s: np.ndarray
    saturated: np.ndarray
    frozen: np.ndarray
    fault: str
    sample_period_s: float

    @property
    def error_m(self) -> np.ndarray:
        """reference - position, as RunRecord.error_m."""
        return self.reference_m - self.position_m


def _pick(index: np.ndarray, wanted: np.ndarray, topic: str, run: str) -> np.ndarray:
    if index.size == 0:
        raise ExtractError(f"run {run}: the bag has no {topic} messages")
    pos = np.searchsorted(index, wanted)
    pos = np.minimum(pos, index.size - 1)
    ok = index[pos] == wanted
    if not np.all(ok):
        miss = wanted[~ok]
        raise ExtractError(
            f"run {run}: {miss.size} of {wanted.size} samples missing on {topic} "
            f"(sample_index {int(miss[0])}..{int(miss[-1])})")
    return pos


def run_trace(samples: Samples, exp: Experiment, sample_period_s: float | None = None
              ) -> RunTrace:
    """Rebuild the run's arrays by sample_index; ExtractError names missing samples."""
    if not exp.is_run:
        raise ExtractError(f"{exp.experiment} {exp.run_id}: no start_index/n_samples "
                           "in its parameters (a group, not a run)")
    T = sample_period_s if sample_period_s is not None else float(
        exp.parameters.get("sample_period_s", samples.sample_period_s()))
    n = exp.n_samples
    wanted = exp.start_index + np.arange(n, dtype=np.int64)
    name = f"{exp.experiment} {exp.run_id}"
    ps = _pick(samples.state_index, wanted, STATE_TOPIC, name)
    pc = _pick(samples.ctrl_index, wanted, CONTROLLER_TOPIC, name)
    pk = _pick(samples.cmd_index, wanted, COMMAND_TOPIC, name)
    faults = [samples.fault[i] for i in ps if samples.fault[i]]
    return RunTrace(
        t_s=np.arange(n) * T,
        position_m=samples.position_m[ps],
        reference_m=samples.reference_m[pc],
        command_a=samples.command_a[pk],
        current_a=samples.current_a[ps],
        error_rate_m_s=samples.error_rate_m_s[pc],
        nct_rate_m_s=samples.nct_rate_m_s[pc],
        saturated=samples.saturated[ps],
        frozen=samples.frozen[pc],
        fault=faults[-1] if faults else "",
        sample_period_s=T,
    )


def comparable(value: Any) -> Any:
    """Dataclasses, tuples and numpy scalars as the plain dict/list/float a YAML round
    trip gives, so a bag metric and a live result_yaml compare with ==."""
    if is_dataclass(value) and not isinstance(value, type):
        value = asdict(value)
    if isinstance(value, Mapping):
        return {str(k): comparable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [comparable(v) for v in value]
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value)
    return value


def _late_commands(samples: Samples, exp: Experiment) -> dict[str, int | None]:
    """Late/missing command counts the sim reported during the run (TimingStats deltas:
    last report before the start to last report up to the stop)."""
    if not samples.timing or exp.stop_ns is None:
        return {"late_commands": None, "missing_commands": None}
    before = [t for t in samples.timing if t[0] <= exp.start_ns]
    upto = [t for t in samples.timing if t[0] <= exp.stop_ns]
    if not upto:
        return {"late_commands": None, "missing_commands": None}
    b = before[-1] if before else (0, 0, 0)
    return {"late_commands": upto[-1][1] - b[1], "missing_commands": upto[-1][2] - b[2]}


def run_metrics(exp: Experiment, trace: RunTrace) -> dict[str, Any]:
    """The tuner's metrics of one run, by the tuner's own functions (see module doc)."""
    from nctf_controller import experiments as ex
    from nctf_controller import metrics as mt

    p, T = exp.parameters, trace.sample_period_s
    x = trace.position_m
    if exp.experiment == "step":
        m = mt.step_metrics(trace.t_s, x, x[0], x[0] + float(p["height_m"]),
                            band_m=float(p.get("band_m", 10e-9)), saturated=trace.saturated)
        return comparable(m)
    if exp.experiment == "staircase":
        n_settle = ex.samples(float(p["settle_s"]), T)
        n_dwell = ex.samples(float(p["dwell_s"]), T)
        n_steps = int(p["n_steps"])
        levels = [float(v) for v in p["levels_m"]]
        step_times = trace.t_s[n_settle + n_dwell * np.arange(n_steps)]
        res = mt.staircase_resolution(trace.t_s, x, step_times, levels[1:],
                                      start_level=levels[0])
        return comparable(res)
    if exp.experiment in ("ultimate_gain_trial", "stability_trial"):
        v = ex.detect_sustained_oscillation(trace.error_m, T)
        if trace.fault:
            v = ex.OscillationVerdict(True, v.amplitude_m, v.growth, trace.fault)
        return comparable(v)
    if exp.experiment == "open_loop":
        from nctf_controller.nct import build_nct

        vel = ex.smoothed_velocity(x, T)
        b = build_nct(trace.t_s, x, vel, trace.command_a,
                      join_factor=float(p.get("join_factor", 1.0)))
        return comparable({"alpha": b.alpha, "K": b.K, "xf": b.xf, "ur": b.ur, "tr": b.tr,
                           "e_join": b.e_join, "circling_radius": b.circling_radius})
    err = trace.error_m
    return comparable({"error_rms_m": float(np.sqrt(np.mean(err**2))),
                       "error_ptp_m": float(np.ptp(err))})


def run_summary(samples: Samples, exp: Experiment, trace: RunTrace) -> dict[str, Any]:
    """Metrics plus the health numbers an engineer checks with them."""
    out = {"metrics": run_metrics(exp, trace)}
    out.update(_late_commands(samples, exp))
    out["saturated_samples"] = int(np.count_nonzero(trace.saturated))
    out["frozen_samples"] = int(np.count_nonzero(trace.frozen))
    out["fault"] = trace.fault
    return out


def compare_live(bag_metrics: Mapping[str, Any], live: Mapping[str, Any] | None
                 ) -> list[str]:
    """Keys where the bag's metric differs from the tuner's live result ([] = equal).

    Only keys present in both are compared; floats must be equal exactly (NaN == NaN).
    """
    if not live:
        return []
    diffs = []
    lv = comparable(live)
    for k, v in bag_metrics.items():
        if k not in lv:
            continue
        if not _same(v, lv[k]):
            diffs.append(f"{k}: bag {v!r} != live {lv[k]!r}")
    return diffs


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, float) and isinstance(b, (float, int)):
        return a == b or (math.isnan(a) and math.isnan(float(b))) or \
            (math.isinf(a) and a == b)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, int) and isinstance(b, float):
        return float(a) == b
    return a == b


def experiment_table(bag: BagReader, kinds: Iterable[str] | None = None
                     ) -> list[dict[str, Any]]:
    """One row per marked experiment: identity, parameters, bag metrics, live result,
    mismatches, or the error that kept it from being analysed."""
    cols: dict[str, Columns] | None = None
    unreadable: BagError | None = None
    try:
        cols = read_markers_and_samples(bag)
    except MissingTopicError:
        raise
    except BagError as exc:  # e.g. a corrupt chunk: the markers alone may still read
        unreadable = exc
    exps = list_experiments(bag, cols)
    want = None if kinds is None else set(kinds)
    samples: Samples | None = None
    rows = []
    for e in exps:
        if want is not None and e.experiment not in want:
            continue
        row: dict[str, Any] = {
            "experiment": e.experiment, "run_id": e.run_id, "parent": e.parent,
            "start_s": e.start_ns / 1e9,
            "stop_s": None if e.stop_ns is None else e.stop_ns / 1e9,
            "success": e.success, "parameters": comparable(e.parameters),
            "live": comparable(e.result) if e.result is not None else None,
        }
        if e.is_run:
            try:
                if unreadable is not None:
                    raise unreadable
                if samples is None:
                    samples = load_samples(bag, cols)
                trace = run_trace(samples, e)
                row.update(run_summary(samples, e, trace))
                row["mismatch"] = compare_live(row["metrics"], e.result)
            except (BagError, ValueError, KeyError, RuntimeError) as exc:
                row["error"] = f"{exc.__class__.__name__}: {exc}"
        rows.append(row)
    return rows
