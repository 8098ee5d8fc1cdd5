"""Frame conversions against hand-worked rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from airobots.models import frames as fr

angle = st.floats(-math.pi, math.pi, allow_nan=False)
pitch_angle = st.floats(-1.5, 1.5, allow_nan=False)


def test_rot_matrix_is_the_seed_diag() -> None:
    assert np.array_equal(fr.ROT_MATRIX, np.diag([1.0, -1.0, -1.0]))
    assert np.array_equal(fr.ROT_MATRIX @ fr.ROT_MATRIX, np.eye(3))


def test_vector_and_array_conversions() -> None:
    assert fr.ned_to_nwu([1.0, 2.0, 3.0]).tolist() == [1.0, -2.0, -3.0]
    assert fr.nwu_to_ned([1.0, -2.0, -3.0]).tolist() == [1.0, 2.0, 3.0]
    assert fr.frd_to_flu([0.0, 0.0, -17.6]).tolist() == [0.0, 0.0, 17.6]
    arr = np.arange(12.0).reshape(4, 3)
    assert np.array_equal(fr.flu_to_frd(fr.frd_to_flu(arr)), arr)
    assert fr.ned_to_nwu(arr).shape == (4, 3)
    with pytest.raises(ValueError, match="3-vector"):
        fr.ned_to_nwu([1.0, 2.0])


def test_euler_closed_forms() -> None:
    x_body = np.array([1.0, 0.0, 0.0])
    y_body = np.array([0.0, 1.0, 0.0])
    # yaw +90 deg: nose from north to east
    r = fr.euler_zyx_to_matrix(0.0, 0.0, math.pi / 2)
    assert np.allclose(r @ x_body, [0.0, 1.0, 0.0], atol=1e-15)
    # pitch +90 deg: nose up, i.e. toward -z NED
    r = fr.euler_zyx_to_matrix(0.0, math.pi / 2, 0.0)
    assert np.allclose(r @ x_body, [0.0, 0.0, -1.0], atol=1e-15)
    # roll +90 deg: right wing down, toward +z NED
    r = fr.euler_zyx_to_matrix(math.pi / 2, 0.0, 0.0)
    assert np.allclose(r @ y_body, [0.0, 0.0, 1.0], atol=1e-15)
    # ZYX order: yaw 90 then pitch 90 puts the nose straight up whatever the yaw
    r = fr.euler_zyx_to_matrix(0.0, math.pi / 4, math.pi / 2)
    s = math.sqrt(0.5)
    assert np.allclose(r @ x_body, [0.0, s, -s], atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(angle, pitch_angle, angle)
def test_euler_round_trip(roll: float, pitch: float, yaw: float) -> None:
    r = fr.euler_zyx_to_matrix(roll, pitch, yaw)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert math.isclose(float(np.linalg.det(r)), 1.0, abs_tol=1e-12)
    back = fr.matrix_to_euler_zyx(r)
    assert np.allclose(fr.euler_zyx_to_matrix(*back), r, atol=1e-12)
    assert math.isclose(back[1], pitch, abs_tol=1e-9)
    assert abs(fr.wrap_angle_float(back[0] - roll)) < 1e-9
    assert abs(fr.wrap_angle_float(back[2] - yaw)) < 1e-9


@pytest.mark.parametrize("pitch", [math.pi / 2, -math.pi / 2])
def test_gimbal_lock_keeps_the_rotation(pitch: float) -> None:
    r = fr.euler_zyx_to_matrix(0.3, pitch, 1.1)
    roll, p, yaw = fr.matrix_to_euler_zyx(r)
    assert roll == 0.0
    assert math.isclose(p, pitch, abs_tol=1e-7)
    assert np.allclose(fr.euler_zyx_to_matrix(roll, p, yaw), r, atol=1e-7)


def test_quaternion_closed_forms() -> None:
    s = math.sqrt(0.5)
    q = fr.matrix_to_quat_xyzw(fr.euler_zyx_to_matrix(0.0, 0.0, math.pi / 2))
    assert np.allclose(q, [0.0, 0.0, s, s], atol=1e-15)
    # 180 deg turns exercise the non-trace branches
    for axis in range(3):
        rot = -np.eye(3)
        rot[axis, axis] = 1.0
        expected = np.zeros(4)
        expected[axis] = 1.0
        assert np.allclose(fr.matrix_to_quat_xyzw(rot), expected, atol=1e-15)
    assert np.allclose(fr.quat_xyzw_to_matrix([0.0, 0.0, 0.0, 2.0]), np.eye(3))
    with pytest.raises(ValueError, match="quaternion"):
        fr.quat_xyzw_to_matrix([0.0, 0.0, 0.0, 0.0])


@settings(max_examples=200, deadline=None)
@given(angle, pitch_angle, angle)
def test_quaternion_round_trip(roll: float, pitch: float, yaw: float) -> None:
    q = fr.euler_zyx_to_quat_xyzw(roll, pitch, yaw)
    assert math.isclose(float(np.linalg.norm(q)), 1.0, abs_tol=1e-12)
    assert q[3] >= 0.0
    r = fr.quat_xyzw_to_matrix(q)
    assert np.allclose(r, fr.euler_zyx_to_matrix(roll, pitch, yaw), atol=1e-12)
    assert np.allclose(fr.euler_zyx_to_matrix(*fr.quat_xyzw_to_euler_zyx(q)), r, atol=1e-12)


def _axis_quat(axis: int, theta: float) -> tuple[float, ...]:
    q = [0.0, 0.0, 0.0, math.cos(theta / 2)]
    q[axis] = math.sin(theta / 2)
    return tuple(q)


def test_attitude_from_simulator_quaternion() -> None:
    assert np.allclose(fr.attitude_ned_from_nwu_quat([0.0, 0.0, 0.0, 1.0]), 0.0)
    th = 0.4
    # about +z up (NWU): nose north -> west, a negative yaw in NED
    assert np.allclose(fr.attitude_ned_from_nwu_quat(_axis_quat(2, th)), [0.0, 0.0, -th])
    # about +y west: nose north -> down, a negative pitch in NED/FRD
    assert np.allclose(fr.attitude_ned_from_nwu_quat(_axis_quat(1, th)), [0.0, -th, 0.0])
    # about +x north: left side up, right side down, a positive roll in FRD
    assert np.allclose(fr.attitude_ned_from_nwu_quat(_axis_quat(0, th)), [th, 0.0, 0.0])


@settings(max_examples=100, deadline=None)
@given(angle, pitch_angle, angle)
def test_attitude_round_trip_and_vector_consistency(roll: float, pitch: float, yaw: float) -> None:
    q_nwu = fr.nwu_quat_from_attitude_ned(roll, pitch, yaw)
    back = fr.attitude_ned_from_nwu_quat(q_nwu)
    assert np.allclose(fr.euler_zyx_to_matrix(*back), fr.euler_zyx_to_matrix(roll, pitch, yaw))
    # a body vector mapped to the world either way gives the same arrow
    v_frd = np.array([0.3, -1.2, 2.0])
    r_ned_frd = fr.euler_zyx_to_matrix(roll, pitch, yaw)
    r_nwu_flu = fr.quat_xyzw_to_matrix(q_nwu)
    via_sim = fr.nwu_to_ned(r_nwu_flu @ fr.frd_to_flu(v_frd))
    assert np.allclose(via_sim, r_ned_frd @ v_frd, atol=1e-12)
    assert np.allclose(fr.r_ned_frd_from_r_nwu_flu(r_nwu_flu), r_ned_frd, atol=1e-12)
    assert np.allclose(fr.r_nwu_flu_from_r_ned_frd(r_ned_frd), r_nwu_flu, atol=1e-12)


def test_wrap_angle() -> None:
    got = fr.wrap_angle([3 * math.pi, -math.pi, 2 * math.pi, 0.5, -7.0])
    assert np.allclose(got, [-math.pi, -math.pi, 0.0, 0.5, -7.0 + 2 * math.pi])
    assert math.isclose(fr.wrap_angle_float(math.pi), -math.pi)
    assert np.all(got >= -math.pi) and np.all(got < math.pi)
