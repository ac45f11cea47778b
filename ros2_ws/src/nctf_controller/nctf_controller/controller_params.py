"""The controller node's parameters and what they make, without ROS: the set-up a mode
gets from the gains in force, and the checks a `ros2 param set` must pass.

The node declares PARAMS (with their ranges) and answers a refused change with the
reason from check_params; controller/load_nct reads NCT files with nct_from_file.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import yaml
from nctf_common.streams import STREAM_DEPTH
from nctf_common.timing import SAMPLE_PERIOD_S

from .control_law import IDLE, NCTF, P_NCTF, PID, ControllerCore, Mode
from .nct import Nct
from .stage import ControlSetup

GAIN_RANGE = (0.0, 1e9)
"""Range of every gain (SI)."""

PARAMS: dict[str, tuple[object, str, tuple[float, float] | None]] = {
    "kp_a_s_per_m": (0.0, "NCTF proportional gain KP (A s/m); 1 A s/mm = 1000", GAIN_RANGE),
    "ki_a_per_m": (0.0, "NCTF integral gain KI (A/m)", GAIN_RANGE),
    "antiwindup": (True, "conditionally-freeze antiwindup, Eq. 6", None),
    "u_max_a": (6.0, "amplifier limit us of Eq. 6 (A)", (0.01, 6.0)),
    "pid.p": (0.0, "PID baseline proportional gain (A/m)", GAIN_RANGE),
    "pid.i": (0.0, "PID baseline integral gain (A/(m s))", GAIN_RANGE),
    "pid.d": (0.0, "PID baseline derivative gain (A s/m)", GAIN_RANGE),
    "pid.i_clamp_max": (6.0, "PID integral term upper clamp (A)", None),
    "pid.i_clamp_min": (-6.0, "PID integral term lower clamp (A)", None),
    "pid.antiwindup_strategy": ("none", "none, back_calculation, conditional_integration",
                                None),
    "pid.tracking_time_constant": (0.0, "back-calculation tracking time (s); 0: auto", None),
    "state_every": (1, "publish controller/state every N samples", None),
    "time_mode": ("lockstep", "the simulator's time mode, lockstep or realtime: the "
                  "stage/state QoS (reliable, best effort); start-up only", None),
    "stream_depth": (STREAM_DEPTH, "history of stage/current_command and controller/state "
                     "(samples): how far a reliable reader outside the process may lag "
                     "without loss (default 5000; 100 in the composed stage); start-up only",
                     None),
}
"""name -> (default, description, (min, max) or None)."""

READ_ONLY = ("time_mode", "stream_depth")


def setup_for(mode: Mode | str, cfg: Mapping[str, Any], nct: Nct | None,
              current_a: float = 0.0) -> ControlSetup:
    """The set-up of `mode` with the gains of cfg (PARAMS' names) and the loaded NCT."""
    opts: dict[str, Any] = {"kp": cfg["kp_a_s_per_m"], "antiwindup": cfg["antiwindup"],
                            "current_a": current_a}
    if mode == NCTF:
        opts["ki"] = cfg["ki_a_per_m"]
    if mode in (P_NCTF, NCTF):
        opts["nct"] = nct
    if mode == PID:
        opts["pid_params"] = {
            "p": cfg["pid.p"], "i": cfg["pid.i"], "d": cfg["pid.d"],
            "i_clamp_max": cfg["pid.i_clamp_max"], "i_clamp_min": cfg["pid.i_clamp_min"],
            "antiwindup_strategy": cfg["pid.antiwindup_strategy"],
            "tracking_time_constant": cfg["pid.tracking_time_constant"],
        }
    return ControlSetup(mode, opts)


def check_params(cfg: Mapping[str, Any], mode: Mode | str, nct: Nct | None) -> None:
    """Raise ValueError (the reason) unless cfg, all of PARAMS with the new values in,
    can run the present mode, NCTF (with an NCT loaded; else idle) and the PID."""
    if not 1 <= int(cfg["state_every"]) <= 10**9:
        raise ValueError("state_every must be in [1, 1e9]")
    for name in ("pid.i_clamp_max", "pid.i_clamp_min", "pid.tracking_time_constant"):
        if not math.isfinite(float(cfg[name])):
            raise ValueError(f"{name} must be finite")
    trial = ControllerCore(SAMPLE_PERIOD_S, float(cfg["u_max_a"]))
    for m in (mode, NCTF if nct else IDLE, PID):
        trial.configure(**setup_for(m, cfg, nct).kwargs())


def nct_from_file(path: str) -> Nct:
    """An NCT saved as YAML: {e_knots, rate_knots, alpha} at the top or under "nct" (what
    the tuner's run_open_loop result file holds); ValueError naming what is wrong."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"cannot read an NCT from {path!r}: {exc}") from exc
    if isinstance(data, dict) and isinstance(data.get("nct"), dict):
        data = data["nct"]
    if not isinstance(data, dict):
        raise ValueError(f"{path!r} holds no NCT mapping (e_knots, rate_knots, alpha)")
    try:
        return Nct.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path!r}: {exc}") from exc
