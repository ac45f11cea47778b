"""Backward-difference velocity estimator."""

from __future__ import annotations

import pytest
from nctf_controller.velocity import BackwardDifference


def test_update_returns_backward_difference():
    bd = BackwardDifference(2e-4, x0=1e-3)
    assert bd.update(1e-3 + 2e-9) == pytest.approx(1e-5, rel=1e-6)  # 2 nm / 0.2 ms
    assert bd.update(1e-3) == pytest.approx(-1e-5, rel=1e-6)


def test_first_update_without_initial_position_gives_zero():
    bd = BackwardDifference(2e-4)
    assert bd.update(5e-3) == 0.0
    assert bd.update(5e-3) == 0.0


def test_reset_avoids_a_spurious_velocity_on_the_next_sample():
    bd = BackwardDifference(2e-4, x0=0.0)
    bd.reset(1e-2)
    assert bd.update(1e-2) == 0.0


def test_quantisation_step_is_laser_resolution_over_t():
    assert BackwardDifference(2e-4).quantisation_step() == pytest.approx(6.2e-6, rel=1e-12)


def test_nonpositive_period_is_refused():
    with pytest.raises(ValueError):
        BackwardDifference(0.0)
