"""NED/FRD wire attitude to the log's z-up frames, against closed forms."""

from __future__ import annotations

import math

import numpy as np
import pytest

from airobots.models.frames import ee_pose_flu, pose_zup_from_ned, quat_xyzw_from_euler_zyx


def _rot(q):
    x, y, z, w = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_position_flips_y_and_z():
    pos, _ = pose_zup_from_ned(*(np.array([v]) for v in (1.0, 2.0, -3.0, 0.0, 0.0, 0.0)))
    assert pos.tolist() == [[1.0, -2.0, 3.0]]


def test_yaw_east_in_ned_points_the_nose_west_negative_in_nwu():
    # yaw +90 deg in NED turns the nose from north to east; in NWU east is -y
    _, q = pose_zup_from_ned(*(np.array([v]) for v in (0.0, 0.0, 0.0, 0.0, 0.0, math.pi / 2)))
    nose = _rot(q[0]) @ np.array([1.0, 0.0, 0.0])
    assert nose == pytest.approx([0.0, -1.0, 0.0], abs=1e-12)


def test_pitch_up_in_frd_lifts_the_nose_in_zup():
    # positive pitch raises the nose: in z-up world the nose gains +z
    _, q = pose_zup_from_ned(*(np.array([v]) for v in (0.0, 0.0, 0.0, 0.0, 0.3, 0.0)))
    nose = _rot(q[0]) @ np.array([1.0, 0.0, 0.0])
    assert nose == pytest.approx([math.cos(0.3), 0.0, math.sin(0.3)], abs=1e-12)


def test_roll_right_in_frd_drops_the_right_wing():
    # positive roll lowers the right wing (FRD +y); in FLU the right wing is -y
    _, q = pose_zup_from_ned(*(np.array([v]) for v in (0.0, 0.0, 0.0, 0.4, 0.0, 0.0)))
    right_wing_flu = np.array([0.0, -1.0, 0.0])
    assert (_rot(q[0]) @ right_wing_flu)[2] == pytest.approx(-math.sin(0.4), abs=1e-12)


def test_general_attitude_is_m_r_m():
    rng = np.random.default_rng(1)
    m = np.diag([1.0, -1.0, -1.0])
    for roll, pitch, yaw in rng.uniform(-1.2, 1.2, size=(20, 3)):
        cr, sr, cp, sp, cy, sy = (
            math.cos(roll),
            math.sin(roll),
            math.cos(pitch),
            math.sin(pitch),
            math.cos(yaw),
            math.sin(yaw),
        )
        rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        r_ned = rz @ ry @ rx
        _, q = pose_zup_from_ned(*(np.array([v]) for v in (0.0, 0.0, 0.0, roll, pitch, yaw)))
        assert _rot(q[0]) == pytest.approx(m @ r_ned @ m, abs=1e-12)
        assert np.linalg.norm(q[0]) == pytest.approx(1.0)


def test_quaternion_of_pure_yaw():
    q = quat_xyzw_from_euler_zyx(np.array([0.0]), np.array([0.0]), np.array([1.0]))
    assert q[0] == pytest.approx([0.0, 0.0, math.sin(0.5), math.cos(0.5)])


def test_end_effector_below_base_is_negative_z_in_flu():
    pos, q = ee_pose_flu(
        np.array([0.1]), np.array([0.02]), np.array([0.3]), np.array([0.0]), (0.05, 0.0, -0.1)
    )
    assert pos[0] == pytest.approx([0.15, -0.02, -0.4])
    assert q[0] == pytest.approx([0.0, 0.0, 0.0, 1.0])
