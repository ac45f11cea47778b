"""The experiments' own checks, on a scripted stage: what they refuse before running, and
what a search reports when the stage gives it nothing to find."""

from __future__ import annotations

import math

import numpy as np
import pytest
from nctf_controller import experiments as ex
from nctf_controller.nct import Nct
from nctf_controller.stage import ControlSetup, RunRecord

T = 2e-4
NCT = Nct(np.array([0.0, 1e-6, 1e-3]), np.array([0.0, 505.0 * 1e-6, 0.1]), 505.0)


class OscillatingStage:
    """Every run's error rings at 1 um and 50 Hz for ever, whatever the controller."""

    sample_period_s = T

    def __init__(self) -> None:
        self.runs = 0
        self.x = 10e-3

    def move_to_rest(self, x_m: float, cold: bool = False) -> None:
        self.x = x_m

    def position_m(self) -> float:
        return self.x

    def set_friction(self, condition: str) -> None:
        raise ValueError("scripted stage")

    def observe(self, kind, params, record, result) -> None:
        return None

    def run(self, setup: ControlSetup, reference_m: np.ndarray) -> RunRecord:
        self.runs += 1
        n = reference_m.size
        t = np.arange(n) * T
        off = np.zeros(n, dtype=bool)
        return RunRecord(t, reference_m - 1e-6 * np.sin(2 * np.pi * 50.0 * t), reference_m,
                         np.zeros(n), np.zeros(n), off, off)


def test_a_stability_search_that_finds_no_stable_zeta_says_so():
    stage = OscillatingStage()
    p = ex.stability_limit_search(stage, NCT, 32.3, 0.2, 0.5, 5.0)
    # walked down by /1.5 from 0.5 until below 1e-3: every zeta tried oscillated
    assert math.isnan(p.zeta_stable)
    assert 1e-3 / 1.5 <= p.zeta_limit < 1.5e-3
    assert stage.runs == 1 + math.floor(math.log(0.5 / 1e-3, 1.5))  # zeta_start, then 15


@pytest.mark.parametrize("start, top", [(0.0, 1.0), (1.0, 0.5), (0.1, math.inf)])
def test_a_stability_search_refuses_bounds_it_cannot_bracket(start, top):
    stage = OscillatingStage()
    with pytest.raises(ValueError, match="zeta_start < zeta_max"):
        ex.stability_limit_search(stage, NCT, 32.3, 0.2, start, top)
    assert stage.runs == 0


def test_a_warm_up_that_would_leave_the_travel_is_refused_before_it_runs():
    stage = OscillatingStage()
    setup = ControlSetup.nctf(NCT, kp=1.0, ki=0.0)
    with pytest.raises(ValueError, match=r"sweep \[-0.01, 0.03\] m leaves the travel"):
        ex.warm_up_run(stage, setup, amplitude_m=20e-3, centre_m=10e-3)
    assert stage.runs == 0
    ex.warm_up_run(stage, setup, amplitude_m=20e-3, centre_m=27.5e-3, duration_s=0.01)
    assert stage.runs == 1


class ThresholdStage(OscillatingStage):
    """Rings (as OscillatingStage) only when the setup's `key` option is at or above
    `limit`; otherwise the error is zero: a stability boundary known exactly."""

    def __init__(self, key: str, limit: float) -> None:
        super().__init__()
        self.key, self.limit = key, limit
        self.tried: list[float] = []

    def run(self, setup: ControlSetup, reference_m: np.ndarray) -> RunRecord:
        value = float(setup.options[self.key])
        self.tried.append(value)
        rec = super().run(setup, reference_m)
        if value < self.limit:
            rec.laser_m = reference_m.copy()
        return rec


def test_the_ultimate_gain_bisection_stops_after_max_bisections():
    full = ThresholdStage("kp", 2400.0)
    ug = ex.ultimate_gain_search(full, NCT, 500.0, 5000.0, rel_tol=1e-6)
    assert ug.kp_stable < 2400.0 <= ug.kpu and ug.kpu / ug.kp_stable - 1 <= 1e-6
    capped = ThresholdStage("kp", 2400.0)
    ug2 = ex.ultimate_gain_search(capped, NCT, 500.0, 5000.0, rel_tol=1e-6, max_bisections=3)
    # 500 -> 750 -> 1125 -> 1687.5 -> 2531.25 brackets in 5 trials, then 3 bisections
    assert len(capped.tried) == 5 + 3
    assert capped.tried[:5] == full.tried[:5]
    assert ug2.kp_stable < 2400.0 <= ug2.kpu


def test_the_stability_search_stops_at_its_absolute_zeta_tolerance():
    from nctf_controller.design import pi_gains

    omega_n = 0.2 / T
    kp_limit = pi_gains(0.7, omega_n, NCT.alpha, 32.3)[0]  # KP grows with zeta
    stage = ThresholdStage("kp", kp_limit)
    p = ex.stability_limit_search(stage, NCT, 32.3, 0.2, 0.5, 5.0, rel_tol=1e-9,
                                  abs_tol=0.01)
    assert p.zeta_stable < 0.7 <= p.zeta_limit <= p.zeta_stable + 0.01
    assert p.zeta_limit - p.zeta_stable > 0.01 / 2  # stopped once inside it, not later
