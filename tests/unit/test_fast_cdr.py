"""The hand-packed CDR of the per-sample messages equals what rclpy's serializer means.

The simulator and controller pack stage/state, stage/truth, stage/current_command and
controller/state into CDR bytes themselves (nctf_common.cdr: faster than rclpy message
objects) and read stage/state and stage/current_command so; every reader (rclpy, the
recorder, rosbags) must get exactly the values that were packed, and the hand readers
exactly what rclpy packed.
"""

from __future__ import annotations

import math
import random

import pytest
from nctf_common import cdr
from nctf_msgs.msg import ControllerState, CurrentCommand, StageState, StageTruth
from rclpy.serialization import deserialize_message, serialize_message

FAULTS = ["", "end_stop_low", "numerical", "ü" * 3]


def _values(rng: random.Random, n: int) -> tuple[float, ...]:
    pool = [0.0, -0.0, 1e-300, -1e300, math.inf, 1.2345e-9, 6.0]
    return tuple(rng.choice(pool) if rng.random() < 0.3 else rng.uniform(-1, 1)
                 for _ in range(n))


@pytest.mark.parametrize("seed", range(20))
def test_stage_state_and_truth_packed_by_the_sim_read_back_field_for_field(seed):
    rng = random.Random(seed)
    sec, nsec, k = rng.randrange(2**31), rng.randrange(10**9), rng.randrange(2**64)
    pos, cur = _values(rng, 2)
    enc = rng.randrange(-2**63, 2**63)
    sat, lim, fault = rng.random() < 0.5, rng.random() < 0.5, rng.choice(FAULTS)
    resets = rng.randrange(2**32)
    m = deserialize_message(
        cdr.stage_state(sec, nsec, k, pos, enc, cur, sat, lim, fault, resets), StageState)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (sec, nsec, "")
    assert (m.sample_index, m.reset_count) == (k, resets)
    assert (m.position_m, m.encoder_count, m.current_a) == (pos, enc, cur)
    assert (m.amplifier_saturated, m.travel_limit_active, m.fault) == (sat, lim, fault)
    # and the controller's reader gets the same from rclpy's own bytes, with a frame_id
    # of any length (other publishers may set one)
    for frame in ("", "a", "abcd", "stage_frame_x"):
        m.header.frame_id = frame
        assert cdr.read_stage_state(serialize_message(m)) == (sec, nsec, k, pos, cur, sat,
                                                              fault, resets)
    vals = _values(rng, 10)
    t = deserialize_message(cdr.stage_truth(sec, nsec, k, vals, fault), StageTruth)
    assert (t.header.stamp.sec, t.sample_index, t.friction_condition) == (sec, k, fault)
    assert (t.table_position_m, t.table_velocity_m_s, t.motor_angle_rad,
            t.motor_velocity_rad_s, t.screw_position_m, t.screw_velocity_m_s,
            t.friction_torque_n_m, t.viscous_torque_n_m, t.screw_nut_force_n,
            t.friction_state) == vals


@pytest.mark.parametrize("seed", range(20))
def test_command_and_controller_state_packed_by_the_controller_read_back(seed):
    rng = random.Random(seed)
    sec, nsec, k = rng.randrange(2**31), rng.randrange(10**9), rng.randrange(2**64)
    (u,) = _values(rng, 1)
    c = deserialize_message(cdr.current_command(sec, nsec, k, u), CurrentCommand)
    assert (c.header.stamp.sec, c.header.stamp.nanosec, c.sample_index, c.current_a) == (
        sec, nsec, k, u)
    # the sim's reader, also with a frame_id of any length (other publishers may set one)
    for frame in ("", "a", "abcd", "stage_frame_x"):
        c.header.frame_id = frame
        assert cdr.read_current_command(serialize_message(c)) == (k, u)
    mode = rng.choice(["idle", "open_loop", "p_nctf", "nctf", "pid", ""])
    vals, frozen, kp, ki = _values(rng, 10), rng.random() < 0.5, *_values(rng, 2)
    m = deserialize_message(cdr.controller_state(
        sec, nsec, k, mode, vals, frozen, kp, ki), ControllerState)
    assert (m.header.stamp.sec, m.sample_index, m.mode) == (sec, k, mode)
    assert (m.reference_m, m.position_m, m.error_m, m.error_rate_m_s, m.nct_rate_m_s,
            m.up_m_s, m.uo_a, m.ui_a, m.u_a, m.command_a) == vals
    assert (m.integrator_frozen, m.kp_a_s_per_m, m.ki_a_per_m) == (frozen, kp, ki)
