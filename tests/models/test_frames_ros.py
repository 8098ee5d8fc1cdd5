"""ROS frames (REP-103/105): ENU world, FLU body, against hand-worked rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from airobots.models import frames as fr

angle = st.floats(-math.pi, math.pi, allow_nan=False)
pitch_angle = st.floats(-1.5, 1.5, allow_nan=False)


def test_ned_to_enu_swaps_north_and_east_and_flips_down() -> None:
    assert fr.ned_to_enu((1.0, 2.0, 3.0)).tolist() == [2.0, 1.0, -3.0]
    pts = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, -5.0]])
    assert fr.ned_to_enu(pts).tolist() == [[0.0, 1.0, 0.0], [1.0, 0.0, 5.0]]
    assert np.array_equal(fr.enu_to_ned(fr.ned_to_enu(pts)), pts)
    assert np.array_equal(fr.R_ENU_NED @ np.array([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    with pytest.raises(ValueError, match="3-vector"):
        fr.ned_to_enu((1.0, 2.0))


def test_level_attitudes_by_hand() -> None:
    # facing north (yaw 0 NED): FLU x along ENU y, so a +90 deg turn about ENU z
    q = fr.quat_enu_flu_from_euler_ned(0.0, 0.0, 0.0)
    assert np.allclose(q, [0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)])
    # facing east (yaw +90 deg NED): FLU axes are ENU's
    q = fr.quat_enu_flu_from_euler_ned(0.0, 0.0, math.pi / 2)
    assert np.allclose(q, [0.0, 0.0, 0.0, 1.0], atol=1e-12)
    # nose up 30 deg (pitch +): the body x points up in ENU
    r = fr.quat_xyzw_to_matrix(fr.quat_enu_flu_from_euler_ned(0.0, math.radians(30), 0.0))
    assert np.allclose(r[:, 0], [0.0, math.cos(math.radians(30)), math.sin(math.radians(30))])
    # right wing down (roll +): the body's left (FLU y) points up
    r = fr.quat_xyzw_to_matrix(fr.quat_enu_flu_from_euler_ned(math.radians(20), 0.0, 0.0))
    assert r[2, 1] == pytest.approx(math.sin(math.radians(20)))


@settings(max_examples=200, deadline=None)
@given(angle, pitch_angle, angle)
def test_enu_flu_quaternion_is_p_r_m_and_round_trips(roll: float, pitch: float, yaw: float) -> None:
    q = fr.quat_enu_flu_from_euler_ned(roll, pitch, yaw)
    expected = fr.R_ENU_NED @ fr.euler_zyx_to_matrix(roll, pitch, yaw) @ fr.ROT_MATRIX
    assert np.allclose(fr.quat_xyzw_to_matrix(q), expected, atol=1e-12)
    back = fr.euler_ned_from_quat_enu_flu(q)
    assert np.allclose(
        fr.euler_zyx_to_matrix(*(float(a) for a in back)),
        fr.euler_zyx_to_matrix(roll, pitch, yaw),
        atol=1e-9,
    )


def test_vectorized_forms_match_the_scalar_ones() -> None:
    rng = np.random.default_rng(3)
    rpy = rng.uniform([-3, -1.5, -3], [3, 1.5, 3], size=(50, 3))
    qs = fr.quats_xyzw_from_euler_zyx(rpy[:, 0], rpy[:, 1], rpy[:, 2])
    for (r, p, y), q in zip(rpy, qs, strict=True):
        assert np.allclose(fr.quat_xyzw_to_matrix(q), fr.euler_zyx_to_matrix(r, p, y), atol=1e-12)
    roll, pitch, yaw = fr.euler_zyx_from_quats_xyzw(qs)
    assert np.allclose(np.stack([roll, pitch, yaw], axis=-1), rpy, atol=1e-9)
    a, b = qs[:10], qs[10:20]
    ab = fr.quat_multiply_xyzw(a, b)
    for i in range(10):
        m = fr.quat_xyzw_to_matrix(a[i]) @ fr.quat_xyzw_to_matrix(b[i])
        assert np.allclose(fr.quat_xyzw_to_matrix(ab[i]), m, atol=1e-12)
    ident = fr.quat_multiply_xyzw(qs, fr.quat_conjugate_xyzw(qs))
    assert np.allclose(np.abs(ident), [0.0, 0.0, 0.0, 1.0], atol=1e-12)
