"""The controller node's parameters without ROS (nctf_controller.controller_params): each
mode's set-up takes the gains it uses, a change that would leave a mode unable to run is
refused with the reason, and NCT files are read with errors that name the problem."""

from __future__ import annotations

import numpy as np
import pytest
from nctf_controller.control_law import IDLE, NCTF, P_NCTF, PID
from nctf_controller.controller_params import PARAMS, check_params, nct_from_file, setup_for
from nctf_controller.nct import Nct

CFG = {name: default for name, (default, _, _) in PARAMS.items()}
NCT = Nct(np.array([0.0, 1e-3]), np.array([0.0, 0.5]), 500.0)


def test_each_mode_takes_the_gains_it_uses():
    cfg = {**CFG, "kp_a_s_per_m": 2400.0, "ki_a_per_m": 1.2e6, "pid.p": 7.0}
    p = setup_for(P_NCTF, cfg, NCT)
    assert p.mode == P_NCTF and p.options["kp"] == 2400.0 and "ki" not in p.options
    assert p.options["nct"] is NCT
    n = setup_for(NCTF, cfg, NCT)
    assert n.options["ki"] == 1.2e6 and n.options["antiwindup"] is True
    assert setup_for(PID, cfg, None).options["pid_params"]["p"] == 7.0
    assert "nct" not in setup_for(IDLE, cfg, NCT).options


@pytest.mark.parametrize(("change", "reason"), [
    ({"state_every": 0}, "state_every must be in"),
    ({"pid.i_clamp_max": float("inf")}, "pid.i_clamp_max must be finite"),
    ({"pid.antiwindup_strategy": "bogus"}, "unknown antiwindup_strategy"),
    ({"pid.i_clamp_min": 3.0}, "i_clamp_min must be <= 0"),
])
def test_changes_a_mode_could_not_run_with_are_refused(change, reason):
    check_params(CFG, IDLE, None)
    with pytest.raises(ValueError, match=reason):
        check_params({**CFG, **change}, IDLE, None)


def test_nctf_without_an_nct_is_refused():
    with pytest.raises(ValueError, match="needs an NCT"):
        check_params(CFG, NCTF, None)
    check_params(CFG, NCTF, NCT)


def test_an_nct_file_reads_at_the_top_or_under_nct(tmp_path):
    f = tmp_path / "ol.yaml"
    f.write_text("alpha_per_s: 498.0\nnct:\n  e_knots: [0.0, 0.001]\n"
                 "  rate_knots: [0.0, 0.5]\n  alpha: 500.0\n")
    assert nct_from_file(str(f)).to_dict() == NCT.to_dict()
    f.write_text("just text\n")
    with pytest.raises(ValueError, match="holds no NCT mapping"):
        nct_from_file(str(f))
    with pytest.raises(ValueError, match="cannot read an NCT"):
        nct_from_file(str(tmp_path / "missing.yaml"))
