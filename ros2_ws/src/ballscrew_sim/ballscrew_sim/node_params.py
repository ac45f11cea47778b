"""The simulator node's own parameters and their checks, without ROS: what a
`ros2 param set` may change and what it is refused with (the node declares these and
answers with the reason; tests check them directly).

Stage parameters (Table 1, friction, sensors: ballscrew_sim.params.flat_params) are
checked by building a plant of them (stage_core.trial_plant); they take effect at the next reset.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from nctf_common.streams import STREAM_DEPTH

from .params import StageParams, flat_params, friction_condition, from_flat
from .stage_core import STAGE_PARAM_NAMES, trial_plant

NODE_PARAMS: dict[str, tuple[object, str]] = {
    "time_mode": ("lockstep", "lockstep (deterministic) or realtime (5 kHz wall clock)"),
    "seed": (0, "laser noise seed; the same seed gives the same run"),
    "initial_position_m": (10e-3, "table position at start-up and default reset (m)"),
    "friction_condition": ("cold", "cold, warm or tfmax_<N m> (Section 6)"),
    "warm_up_energy_j": (300.0, "friction energy that warms the stage by 1-1/e (J); 0 off"),
    "watchdog_samples": (50, "realtime: samples without a command before current -> 0"),
    "clock_every": (5, "publish /clock every N samples (5: 1 kHz)"),
    "publish_truth": (True, "publish stage/truth (ground truth for analysis)"),
    "truth_every": (1, "publish stage/truth every N samples (1: every sample)"),
    "stats_every": (500, "publish stage/timing every N samples"),
    "lockstep_resend_s": (0.5, "lockstep: republish the waiting sample after this wall time"),
    "stream_depth": (STREAM_DEPTH, "history of stage/state and stage/truth (samples): how "
                     "far a reliable reader outside the process may lag without loss "
                     "(default 5000; 100 in the composed stage); start-up only"),
}
"""name -> (default, description) of the node's own parameters."""

READ_ONLY = ("time_mode", "stream_depth", "sample_period_s")

COUNT_PARAMS = ("watchdog_samples", "clock_every", "stats_every", "truth_every")
"""Counts in samples, >= 1; read per sample from attributes, refreshed on a change."""

STAGE_PARAMS: dict[str, tuple[object, str]] = {
    name: (value, "stage parameter, SI (see ballscrew_sim/params.py); next reset")
    for name, value in flat_params(StageParams()).items()}
"""name -> (default, description) of the stage parameters (dotted, SI)."""


def check_sample_period(sample_period_s: object, graph_period_s: float) -> None:
    """Raise ValueError (the reason) unless the stage runs at the graph's fixed period:
    the controller and the tuner run at it (the in-process core takes any)."""
    if sample_period_s != graph_period_s:
        raise ValueError(
            f"sample_period_s {sample_period_s!r} s: the controller and the tuner run at "
            f"{graph_period_s} s (5 kHz); the graph's period is fixed (the in-process core "
            "takes any)")


def check_changes(changes: Mapping[str, object], stage_values: Mapping[str, float]) -> None:
    """Raise ValueError (the reason) if `changes` (name -> new value) may not be set;
    `stage_values` are the stage parameters in force."""
    try:
        stage = {k: v for k, v in changes.items() if k in STAGE_PARAM_NAMES}
        if stage:
            trial_plant(from_flat({**stage_values, **stage}))
        if "friction_condition" in changes:
            friction_condition(StageParams(), str(changes["friction_condition"]))
        for name in COUNT_PARAMS:
            if name in changes and not 1 <= int(changes[name]) <= 10**9:
                raise ValueError(f"{name} must be in [1, 1e9]")
        if "lockstep_resend_s" in changes and not (
                0.01 <= float(changes["lockstep_resend_s"]) <= 3600.0):
            raise ValueError("lockstep_resend_s must be in [0.01, 3600] s")
        if "initial_position_m" in changes and not math.isfinite(
                float(changes["initial_position_m"])):
            raise ValueError("initial_position_m must be finite")
        if "warm_up_energy_j" in changes and not (
                0.0 <= float(changes["warm_up_energy_j"]) < math.inf):
            raise ValueError("warm_up_energy_j must be finite and >= 0")
        if "seed" in changes and not 0 <= int(changes["seed"]) < 2**63:
            raise ValueError("seed must be in [0, 2^63)")
    except (TypeError, ArithmeticError) as exc:
        raise ValueError(str(exc) or repr(exc)) from exc
