"""The controller's service requests as checked values, and its run replies, without
ROS: what controller/start_run arms, the NCT controller/load_nct loads, the gains
controller/set_mode sets, and what controller/get_run answers.

The functions read the request's fields by name (nctf_msgs' StartRun, LoadNct,
SetControllerMode and GetRun), so the node only passes messages through and the checks
are tested with plain objects.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from nctf_common.timing import SAMPLE_PERIOD_S

from .control_law import NCTF, OPEN_LOOP, P_NCTF, ControllerCore
from .controller_params import nct_from_file
from .nct import Nct
from .runs import Run, RunSpec
from .stage import ControlSetup

SET_MODE_GAINS = {
    "kp_a_s_per_m": ("kp_a_s_per_m", float),
    "ki_a_per_m": ("ki_a_per_m", float),
    "antiwindup": ("antiwindup", bool),
    "pid.p": ("pid_kp_a_per_m", float),
    "pid.i": ("pid_ki_a_per_m_s", float),
    "pid.d": ("pid_kd_a_s_per_m", float),
}
"""Controller parameter -> (controller/set_mode field, type): the gains a set_mode with
set_gains sets, all or none."""


def request_fields(msg: Any) -> tuple:
    """A message's field values, arrays as tuples: equal for equal requests (its CDR
    bytes are not: the padding is not cleared)."""
    return tuple((n, tuple(v) if not isinstance(v, (str, bytes, int, float, bool)) else v)
                 for n in msg.get_fields_and_field_types() for v in [getattr(msg, n)])


def run_spec(req: Any, loaded: Nct | None, u_max_a: float) -> RunSpec:
    """The run a controller/start_run request arms, checked (ValueError: the reason).
    An empty NCT in the request means the loaded one; an open-loop run without a
    duration holds its current to the end."""
    nct = loaded
    if len(req.nct_error_m):
        nct = Nct(np.asarray(req.nct_error_m, float), np.asarray(req.nct_rate_m_s, float),
                  float(req.nct_alpha_per_s))
    opts = {"kp": req.kp_a_s_per_m, "ki": req.ki_a_per_m, "antiwindup": req.antiwindup,
            "current_a": req.current_a, "duration_s": req.current_duration_s}
    if req.mode in (P_NCTF, NCTF):
        opts["nct"] = nct
    if req.mode == OPEN_LOOP and req.current_duration_s <= 0.0:
        opts["duration_s"] = math.inf
    spec = RunSpec(req.run_id, ControlSetup(req.mode, opts),
                   [int(i) for i in req.reference_index], [float(r) for r in req.reference_m],
                   int(req.n_samples), request_fields(req)).validate()
    ControllerCore(SAMPLE_PERIOD_S, u_max_a).configure(**spec.setup.kwargs())
    return spec


def loaded_nct(req: Any) -> Nct:
    """The NCT of a controller/load_nct request: its points (the origin implied) or a
    YAML file (ValueError or TypeError: the reason)."""
    if len(req.error_m):
        e = np.r_[0.0, np.asarray(req.error_m, float)]
        rate = np.r_[0.0, np.asarray(req.error_rate_m_s, float)]
        return Nct(e, rate, float(req.alpha_per_s))
    if req.file:
        return nct_from_file(req.file)
    raise ValueError("give the NCT points or a file")


def set_mode_gains(req: Any) -> dict[str, float | bool]:
    """Controller parameter -> value of a controller/set_mode request (none without
    set_gains)."""
    if not req.set_gains:
        return {}
    return {param: kind(getattr(req, field)) for param, (field, kind) in SET_MODE_GAINS.items()}


def fill_run_reply(res: Any, run_id: str, run: Run | None, going: bool, progress: int,
                   idle_s: float) -> Any:
    """controller/get_run's answer: a finished run's traces, else how far it is (or
    that there is no such run). idle_s: wall time since the last stage sample."""
    if run is None:
        res.success = going
        res.message = (f"running: {progress} samples, last stage sample {idle_s:.2f} s ago"
                       if going else f"no run {run_id!r}")
        res.samples_done = progress
        res.since_last_sample_s = idle_s
        return res
    rec = run.to_record(SAMPLE_PERIOD_S)
    res.success, res.done, res.fault = True, True, rec.fault
    res.samples_done = rec.t_s.size
    res.message = f"run {run_id}: {rec.t_s.size} samples" + (
        f", {rec.missed_samples} of them missed (held)" if rec.missed_samples else "")
    res.start_index = run.start_index
    res.missed_samples = rec.missed_samples
    res.time_s, res.position_m = rec.t_s.tolist(), rec.laser_m.tolist()
    res.reference_m, res.command_a = rec.reference_m.tolist(), rec.command_a.tolist()
    res.current_a = rec.current_a.tolist()
    res.saturated, res.frozen = rec.saturated.tolist(), rec.frozen.tolist()
    return res
