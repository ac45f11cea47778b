"""What the tuner's experiments leave for the next ones: each missing piece refused naming
the experiment to run first, compensators looked up by name ("" the last)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from nctf_controller.control_law import Mode
from nctf_controller.design import design_compensators
from nctf_controller.nct import Nct
from nctf_controller.tuning_state import TunerState

COMPS = design_compensators(2400.0, 505.0, 0.0323, 2e-4, [0.02, 0.1, 0.3], 0.6,
                            ["A", "B", "C"])


def test_missing_pieces_are_refused_naming_what_to_run_first():
    s = TunerState()
    with pytest.raises(ValueError, match="no NCT yet: run the open-loop experiment"):
        s.need_open_loop()
    with pytest.raises(ValueError, match="no KPu: run find_ultimate_gain first"):
        s.need_kpu()
    with pytest.raises(ValueError, match="no compensators yet: run design_compensators"):
        s.compensator("A")


def test_compensators_are_found_by_name_and_the_empty_name_is_the_last():
    s = TunerState(kpu_a_s_per_m=2400.0, compensators=COMPS)
    assert s.need_kpu() == 2400.0
    assert s.compensator("B") is COMPS[1]
    assert s.compensator("") is COMPS[-1]
    with pytest.raises(ValueError, match=r"unknown compensator 'Z'; have A, B, C"):
        s.compensator("Z")


def test_an_nctf_setup_is_the_named_compensator_on_the_last_nct():
    s = TunerState(compensators=COMPS)
    with pytest.raises(ValueError, match="no NCT yet"):
        s.nctf_setup("A")
    nct = Nct(np.array([0.0, 1e-6, 1e-3]), np.array([0.0, 505.0 * 1e-6, 0.1]), 505.0)
    s.open_loop = SimpleNamespace(nct=nct)  # what the setup takes of an OpenLoopResult
    setup = s.nctf_setup("A", antiwindup=False)
    assert setup.mode == Mode.NCTF
    assert setup.options == {"nct": nct, "kp": COMPS[0].kp, "ki": COMPS[0].ki,
                             "antiwindup": False}
