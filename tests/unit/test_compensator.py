"""NCTF compensator: the NCT block, the PI law and every case of the Eq. (6) antiwindup.

Numbers are powers of two so that the saturation boundary |uo + ui| == u_max is hit
exactly: kp = 1024 A s/m, ki T = 2**20 A/m * 2**-12 s = 256 A s/m, up = +-2**-8 m/s.
"""

from __future__ import annotations

import math

import pytest
from nctf_controller.compensator import NctfCompensator
from nctf_controller.nct import Nct

T = 2.0**-12
KP = 1024.0
KI = 2.0**20
UP = 2.0**-8  # uo = 4 A, ki T up = 1 A


def comp(ki: float = KI, antiwindup: bool = True) -> NctfCompensator:
    return NctfCompensator(Nct.linear(500.0), KP, ki, T, u_max=6.0, antiwindup=antiwindup)


def test_nct_block_output_is_error_rate_minus_nct_rate():
    c = comp(ki=0.0)
    e, e_rate = 1e-6, -1e-4
    u = c.update(e, e_rate)
    assert c.nct_rate == pytest.approx(-5e-4, rel=1e-12)
    assert c.up == pytest.approx(e_rate + 500.0 * e, rel=1e-12)  # alpha e - v on the line
    assert u == pytest.approx(KP * 4e-4, rel=1e-12)
    assert (c.e, c.e_rate, c.uo, c.ui, c.u) == (e, e_rate, c.up * KP, 0.0, u)


def test_p_only_has_no_integral():
    c = comp(ki=0.0)
    for _ in range(10):
        c.update(0.0, UP)
    assert c.integral == 0.0 and c.u == 4.0


def test_output_uses_integral_before_this_samples_update():
    c = comp()
    assert c.update(0.0, UP) == 4.0  # ui = 0 in the output ...
    assert c.ui == 0.0 and c.integral == 1.0  # ... then updated by ki T up
    assert c.update(0.0, UP) == 5.0
    assert c.ui == 1.0 and c.integral == 2.0


def test_antiwindup_does_not_freeze_when_not_saturated_even_with_same_sign():
    c = comp()
    c.update(0.0, UP)
    c.update(0.0, UP)  # |uo + ui| = 5 < 6, up * ui > 0
    assert not c.frozen and c.integral == 2.0


def test_antiwindup_does_not_freeze_at_exactly_the_limit():
    c = comp()
    for _ in range(3):
        c.update(0.0, UP)  # third sample: |4 + 2| == 6, not > 6
    assert c.u == 6.0 and not c.frozen and c.integral == 3.0


def test_antiwindup_freezes_when_saturated_and_integrator_input_same_sign():
    c = comp()
    for _ in range(4):
        c.update(0.0, UP)  # fourth sample: 4 + 3 = 7 > 6, up > 0, ui > 0
    assert c.frozen and c.u == 6.0 and c.ui == 3.0 and c.integral == 3.0


def test_antiwindup_freezes_when_saturated_with_zero_integral():
    # Eq. (6) uses e * ui >= 0, so ui == 0 counts as the same sign
    c = comp()
    c.update(0.0, 4 * UP)  # uo = 16 A
    assert c.frozen and c.integral == 0.0 and c.u == 6.0


def test_antiwindup_integrates_when_saturated_but_integrator_input_opposite_sign():
    c = comp()
    for _ in range(3):
        c.update(0.0, UP)  # ui = 3
    c.update(0.0, -4 * UP)  # uo = -16, ui = 3: |-13| > 6 but up * ui < 0: unwind
    assert not c.frozen and c.u == -6.0 and c.integral == 3.0 - 4.0


def test_antiwindup_freezes_negative_saturation_with_negative_integral():
    c = comp()
    c.update(0.0, -UP)
    c.update(0.0, -UP)  # ui = -2
    c.update(0.0, -4 * UP)  # uo = -16, ui = -2: saturated, up * ui > 0
    assert c.frozen and c.u == -6.0 and c.integral == -2.0


def test_without_antiwindup_the_integrator_winds_up_while_saturated():
    c = comp(antiwindup=False)
    for _ in range(10):
        c.update(0.0, UP)
    assert not c.frozen and c.u == 6.0 and c.integral == 10.0


def test_antiwindup_holds_the_integral_over_a_long_saturated_stretch():
    on, off = comp(antiwindup=True), comp(antiwindup=False)
    for c in (on, off):
        c.update(0.0, UP)  # ui = 1 A, unsaturated
        for _ in range(100):
            c.update(0.0, 4 * UP)  # uo = 16 A: saturated in the reaching phase
    assert on.integral == 1.0  # frozen from the first saturated sample on
    assert off.integral == 1.0 + 100 * 4.0  # winds up by ki T up each sample


def test_output_is_clipped_to_u_max():
    c = comp(ki=0.0)
    assert c.update(0.0, 1.0) == 6.0
    assert c.update(0.0, -1.0) == -6.0
    assert c.uo == -KP


def test_reset_zeroes_integral_and_last_values():
    c = comp()
    c.update(0.0, UP)
    c.reset()
    assert c.integral == 0.0
    assert (c.e, c.up, c.uo, c.ui, c.u, c.frozen) == (0.0, 0.0, 0.0, 0.0, 0.0, False)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"kp": -1.0},
        {"kp": math.nan},
        {"ki": -1.0},
        {"ki": math.inf},
        {"T": 0.0},
        {"u_max": 0.0},
        {"u_max": math.inf},
    ],
)
def test_invalid_gains_are_refused(kwargs):
    args = {"nct": Nct.linear(500.0), "kp": 1.0, "ki": 1.0, "T": 2e-4, "u_max": 6.0} | kwargs
    with pytest.raises(ValueError):
        NctfCompensator(**args)


def test_non_nct_trajectory_is_refused():
    with pytest.raises(ValueError, match="Nct"):
        NctfCompensator(lambda e: -500.0 * e, 1.0, 0.0, 2e-4)
