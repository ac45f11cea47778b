"""The controller's service requests without ROS (nctf_controller.controller_requests):
what start_run arms and refuses, the NCT load_nct builds, the gains set_mode sets, and
get_run's answer for a finished run, one going and an unknown id."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from nctf_controller.control_law import NCTF, OPEN_LOOP
from nctf_controller.controller_requests import (
    SET_MODE_GAINS,
    fill_run_reply,
    loaded_nct,
    run_spec,
    set_mode_gains,
)
from nctf_controller.nct import Nct
from nctf_controller.runs import Run

NCT = Nct(np.array([0.0, 1e-3]), np.array([0.0, 0.5]), 500.0)


class Request(SimpleNamespace):
    """A plain stand-in for a StartRun request: its fields, in declaration order."""

    def get_fields_and_field_types(self) -> dict[str, str]:
        return {name: "" for name in vars(self)}


def start_run(**fields) -> Request:
    base = dict(run_id="r1", mode=NCTF, kp_a_s_per_m=2400.0, ki_a_per_m=1.2e6,
                antiwindup=True, current_a=0.0, current_duration_s=0.0, nct_error_m=[],
                nct_rate_m_s=[], nct_alpha_per_s=0.0, reference_index=[0, 100],
                reference_m=[5e-3, 5.00001e-3], n_samples=500, start_index=0)
    return Request(**{**base, **fields})


def test_an_nctf_run_takes_the_loaded_nct_unless_the_request_brings_one():
    spec = run_spec(start_run(), NCT, 6.0)
    assert spec.setup.options["nct"] is NCT and spec.setup.options["ki"] == 1.2e6
    own = run_spec(start_run(nct_error_m=[0.0, 2e-3], nct_rate_m_s=[0.0, 0.8],
                             nct_alpha_per_s=400.0), NCT, 6.0)
    assert own.setup.options["nct"].alpha == 400.0
    assert own.request != spec.request  # a retry is told from a new run by its fields
    assert run_spec(start_run(), NCT, 6.0).request == spec.request


def test_an_open_loop_run_without_a_duration_holds_its_current_to_the_end():
    spec = run_spec(start_run(mode=OPEN_LOOP, current_a=1.0), None, 6.0)
    assert spec.setup.options["duration_s"] == math.inf
    timed = run_spec(start_run(mode=OPEN_LOOP, current_a=1.0, current_duration_s=0.1), None,
                     6.0)
    assert timed.setup.options["duration_s"] == 0.1


@pytest.mark.parametrize(("fields", "nct", "reason"), [
    ({}, None, "needs an NCT"),
    ({"mode": "spin"}, NCT, "unknown mode"),
    ({"n_samples": 0}, NCT, "n_samples 0 must be in"),
    ({"reference_index": [5, 100]}, NCT, "first reference change point"),
    ({"reference_m": [5e-3, math.nan]}, NCT, "must be finite"),
])
def test_a_run_the_controller_could_not_run_is_refused_with_the_reason(fields, nct, reason):
    with pytest.raises(ValueError, match=reason):
        run_spec(start_run(**fields), nct, 6.0)


def test_load_nct_implies_the_origin_and_needs_points_or_a_file():
    req = SimpleNamespace(error_m=[1e-3], error_rate_m_s=[0.5], alpha_per_s=500.0, file="")
    assert loaded_nct(req).to_dict() == NCT.to_dict()
    with pytest.raises(ValueError, match="give the NCT points or a file"):
        loaded_nct(SimpleNamespace(error_m=[], file=""))


def test_set_mode_sets_every_gain_or_none():
    fields = {field: 3.0 for field, _kind in SET_MODE_GAINS.values()} | {"antiwindup": 0}
    gains = set_mode_gains(SimpleNamespace(set_gains=True, **fields))
    assert gains.keys() == SET_MODE_GAINS.keys() and gains["pid.d"] == 3.0
    assert gains["antiwindup"] is False
    assert set_mode_gains(SimpleNamespace(set_gains=False, **fields)) == {}


def test_get_run_answers_the_traces_of_a_finished_run_and_the_progress_of_one_going():
    run = Run(run_spec(start_run(n_samples=3), NCT, 6.0), start_index=40)
    for k in range(3):
        run.record(5e-3 + k * 1e-9, 5e-3, 0.1 * k, 0.1 * k, False, k == 2, "")
    res = fill_run_reply(SimpleNamespace(), "r1", run, False, 3, 0.01)
    assert res.success and res.done and res.start_index == 40 and res.samples_done == 3
    assert res.position_m[2] == pytest.approx(5e-3 + 2e-9) and res.frozen == [False, False, True]
    going = fill_run_reply(SimpleNamespace(), "r1", None, True, 120, 0.25)
    assert going.success and going.samples_done == 120
    assert going.message == "running: 120 samples, last stage sample 0.25 s ago"
    unknown = fill_run_reply(SimpleNamespace(), "r9", None, False, 0, 0.0)
    assert not unknown.success and unknown.message == "no run 'r9'"
