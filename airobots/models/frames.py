"""The one place that converts between frames of reference.

Control law and wire: world NED (x north, y east, z down), body FRD (x
forward, y right, z down). Simulator (PyBullet): world NWU (z up), body FLU.
`ROT_MATRIX = diag(1, -1, -1)` maps NED <-> NWU and FRD <-> FLU; it is its
own inverse, so every pair of conversions below is the same sign flip.

Attitude: ZYX Euler angles (yaw about z, then pitch about the new y, then
roll about the newest x), `R = Rz(yaw) Ry(pitch) Rx(roll)`, which maps body
vectors to world vectors (`v_world = R @ v_body`). Quaternions are
`(x, y, z, w)` as PyBullet orders them, unit norm, and describe the same
body-to-world rotation. The body-to-world rotation in control-law frames is
`R_ned_frd = M @ R_nwu_flu @ M` with `M = ROT_MATRIX`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from airobots.models.vec3 import Mat3

FloatArray = NDArray[np.float64]

ROT_MATRIX: FloatArray = np.diag([1.0, -1.0, -1.0])
ROT_MATRIX.setflags(write=False)

_FLIP = np.array([1.0, -1.0, -1.0])
_FLIP_OUTER = np.outer(_FLIP, _FLIP)


def _flip(v: ArrayLike) -> FloatArray:
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"expected a 3-vector or an (N, 3) array, got shape {arr.shape}")
    return arr * _FLIP


def ned_to_nwu(v: ArrayLike) -> FloatArray:
    """World vector(s) NED -> NWU; `v` is (3,) or (N, 3), any unit."""
    return _flip(v)


def nwu_to_ned(v: ArrayLike) -> FloatArray:
    """World vector(s) NWU -> NED; `v` is (3,) or (N, 3), any unit."""
    return _flip(v)


def frd_to_flu(v: ArrayLike) -> FloatArray:
    """Body vector(s) FRD -> FLU; `v` is (3,) or (N, 3), any unit."""
    return _flip(v)


def flu_to_frd(v: ArrayLike) -> FloatArray:
    """Body vector(s) FLU -> FRD; `v` is (3,) or (N, 3), any unit."""
    return _flip(v)


def wrap_angle(angle_rad: ArrayLike) -> FloatArray:
    """Wrap angle(s) in rad into [-pi, pi)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    return np.asarray((a + math.pi) % (2.0 * math.pi) - math.pi, dtype=np.float64)


def wrap_angle_float(angle_rad: float) -> float:
    """Wrap one angle in rad into [-pi, pi), as a Python float."""
    return (angle_rad + math.pi) % (2.0 * math.pi) - math.pi


def euler_zyx_to_matrix(roll_rad: float, pitch_rad: float, yaw_rad: float) -> FloatArray:
    """Body-to-world rotation matrix (3, 3) from ZYX Euler angles in rad.

    Arguments are in the order roll, pitch, yaw (as `Pose` lists them); the
    rotation is applied yaw first: `R = Rz(yaw) @ Ry(pitch) @ Rx(roll)`.
    """
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def euler_zyx_to_rows(roll_rad: float, pitch_rad: float, yaw_rad: float) -> Mat3:
    """`euler_zyx_to_matrix` as a tuple of row tuples of floats (`models/vec3.Mat3`).

    For the 100 Hz paths: the same entries computed the same way, no numpy array.
    """
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    return (
        (cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
        (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
        (-sp, cp * sr, cp * cr),
    )


def matrix_to_euler_zyx(rot: ArrayLike) -> tuple[float, float, float]:
    """ZYX Euler angles `(roll, pitch, yaw)` in rad from a body-to-world matrix.

    Pitch is in [-pi/2, pi/2], roll and yaw in [-pi, pi]. At gimbal lock
    (pitch = +-pi/2) roll is set to 0 and the whole rotation about z goes to yaw.
    """
    r = np.asarray(rot, dtype=np.float64)
    sp = -float(r[2, 0])
    sp = max(-1.0, min(1.0, sp))
    pitch = math.asin(sp)
    if abs(sp) < 1.0 - 1e-12:
        roll = math.atan2(float(r[2, 1]), float(r[2, 2]))
        yaw = math.atan2(float(r[1, 0]), float(r[0, 0]))
    else:
        roll = 0.0
        # with cos(pitch) = 0, r[0,1] = -sin(yaw -+ roll), r[1,1] = cos(yaw -+ roll)
        yaw = math.atan2(-float(r[0, 1]), float(r[1, 1]))
    return roll, pitch, yaw


def quat_xyzw_to_matrix(q_xyzw: Sequence[float] | ArrayLike) -> FloatArray:
    """Rotation matrix (3, 3) from a quaternion `(x, y, z, w)`; normalised first."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    n = math.sqrt(sum(float(c) * float(c) for c in q)) if q.shape == (4,) else 0.0
    if q.shape != (4,) or n == 0.0:
        raise ValueError(f"expected a non-zero quaternion (x, y, z, w), got {q!r}")
    x, y, z, w = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat_xyzw(rot: ArrayLike) -> tuple[float, float, float, float]:
    """Unit quaternion `(x, y, z, w)` from a rotation matrix, with w >= 0.

    Shepperd's method: divide by the largest of the four diagonal
    combinations, which keeps the result accurate near 180 deg rotations.
    """
    r = np.asarray(rot, dtype=np.float64)
    tr = float(r[0, 0] + r[1, 1] + r[2, 2])
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        w = 0.25 * s
        x = (r[2, 1] - r[1, 2]) / s
        y = (r[0, 2] - r[2, 0]) / s
        z = (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        w = (r[2, 1] - r[1, 2]) / s
        x = 0.25 * s
        y = (r[0, 1] + r[1, 0]) / s
        z = (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        w = (r[0, 2] - r[2, 0]) / s
        x = (r[0, 1] + r[1, 0]) / s
        y = 0.25 * s
        z = (r[1, 2] + r[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        w = (r[1, 0] - r[0, 1]) / s
        x = (r[0, 2] + r[2, 0]) / s
        y = (r[1, 2] + r[2, 1]) / s
        z = 0.25 * s
    x, y, z, w = float(x), float(y), float(z), float(w)
    # plain floats, not np.linalg.norm: BLAS picks its kernel by CPU (models/vec3.py)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    if w < 0.0:
        return -x, -y, -z, -w
    return x, y, z, w


def euler_zyx_to_quat_xyzw(
    roll_rad: float, pitch_rad: float, yaw_rad: float
) -> tuple[float, float, float, float]:
    """Quaternion `(x, y, z, w)` of the ZYX Euler angles in rad (same frames)."""
    return matrix_to_quat_xyzw(euler_zyx_to_matrix(roll_rad, pitch_rad, yaw_rad))


def quat_xyzw_to_euler_zyx(q_xyzw: Sequence[float] | ArrayLike) -> tuple[float, float, float]:
    """ZYX Euler angles `(roll, pitch, yaw)` in rad of a quaternion (same frames)."""
    return matrix_to_euler_zyx(quat_xyzw_to_matrix(q_xyzw))


def r_ned_frd_from_r_nwu_flu(r_nwu_flu: ArrayLike) -> FloatArray:
    """Body-to-world rotation in NED/FRD from the one in NWU/FLU: `M R M`."""
    return _flip_rows_and_columns(r_nwu_flu)


def _flip_rows_and_columns(r: ArrayLike) -> FloatArray:
    # M R M with M = diag(1, -1, -1) is a sign flip: exact, and no BLAS matmul (vec3.py)
    return np.asarray(r, dtype=np.float64) * _FLIP_OUTER


def r_nwu_flu_from_r_ned_frd(r_ned_frd: ArrayLike) -> FloatArray:
    """Body-to-world rotation in NWU/FLU from the one in NED/FRD: `M R M`."""
    return _flip_rows_and_columns(r_ned_frd)


def attitude_ned_from_nwu_quat(
    q_xyzw_nwu_flu: Sequence[float] | ArrayLike,
) -> tuple[float, float, float]:
    """Wire attitude `(roll, pitch, yaw)` in rad (NED/FRD, ZYX) from the
    simulator's body quaternion `(x, y, z, w)` (FLU body in NWU world)."""
    r = r_ned_frd_from_r_nwu_flu(quat_xyzw_to_matrix(q_xyzw_nwu_flu))
    return matrix_to_euler_zyx(r)


def nwu_quat_from_attitude_ned(
    roll_rad: float, pitch_rad: float, yaw_rad: float
) -> tuple[float, float, float, float]:
    """Simulator body quaternion `(x, y, z, w)` (FLU in NWU) from the wire
    attitude `(roll, pitch, yaw)` in rad (NED/FRD, ZYX)."""
    r = r_nwu_flu_from_r_ned_frd(euler_zyx_to_matrix(roll_rad, pitch_rad, yaw_rad))
    return matrix_to_quat_xyzw(r)


# -- ROS (REP-103/105): world ENU (x east, y north, z up), body FLU ----------------------------
#
# NED -> ENU swaps x and y and negates z: a rotation by pi about (1, 1, 0)/sqrt(2), so
# R_enu_flu = P R_ned_frd M with P = R_ENU_NED and M = ROT_MATRIX (FLU <-> FRD, pi about x).
# In quaternions: q_enu_flu = q_P * q_ned_frd * q_M.

R_ENU_NED: FloatArray = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
R_ENU_NED.setflags(write=False)

_Q_ENU_NED = np.array([math.sqrt(0.5), math.sqrt(0.5), 0.0, 0.0])  # xyzw of R_ENU_NED
_Q_FRD_FLU = np.array([1.0, 0.0, 0.0, 0.0])  # xyzw of ROT_MATRIX


def _vec3(v: ArrayLike) -> FloatArray:
    arr = np.asarray(v, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"expected a 3-vector or an (N, 3) array, got shape {arr.shape}")
    return arr


def ned_to_enu(v: ArrayLike) -> FloatArray:
    """World vector(s) NED -> ENU (ROS `map`): (x, y, z) -> (y, x, -z); (3,) or (N, 3)."""
    arr = _vec3(v)
    return np.stack([arr[..., 1], arr[..., 0], -arr[..., 2]], axis=-1)


def enu_to_ned(v: ArrayLike) -> FloatArray:
    """World vector(s) ENU -> NED: (x, y, z) -> (y, x, -z); (3,) or (N, 3)."""
    return ned_to_enu(v)


def quat_multiply_xyzw(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product `a * b` of quaternions (x, y, z, w), (4,) or (N, 4), broadcast:
    the rotation `b` first, then `a`."""
    p, q = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    ax, ay, az, aw = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    bx, by, bz, bw = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def quat_conjugate_xyzw(q: ArrayLike) -> FloatArray:
    """Inverse of unit quaternion(s) (x, y, z, w), (4,) or (N, 4)."""
    arr = np.asarray(q, dtype=np.float64)
    return arr * np.array([-1.0, -1.0, -1.0, 1.0])


# -- vectorized, for whole logs: wire attitude (NED world, FRD body, ZYX Euler) to the
# log's z-up frames. Foxglove and Rerun draw z up, so the log shows the world as the
# simulator's NWU and the body as FLU. Flipping y and z of both frames
# (M = diag(1, -1, -1)) turns R_ned_frd(roll, pitch, yaw) into
# M R M = Rz(-yaw) Ry(-pitch) Rx(roll): the same ZYX chain with pitch and yaw negated.


def quat_xyzw_from_euler_zyx(
    roll_rad: np.ndarray, pitch_rad: np.ndarray, yaw_rad: np.ndarray
) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll), angles in rad."""
    cr, sr = np.cos(roll_rad / 2), np.sin(roll_rad / 2)
    cp, sp = np.cos(pitch_rad / 2), np.sin(pitch_rad / 2)
    cy, sy = np.cos(yaw_rad / 2), np.sin(yaw_rad / 2)
    return np.stack(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ],
        axis=-1,
    )


def pose_zup_from_ned(
    x_m: np.ndarray,
    y_m: np.ndarray,
    z_m: np.ndarray,
    roll_rad: np.ndarray,
    pitch_rad: np.ndarray,
    yaw_rad: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """NED position and ZYX attitude -> ((N, 3) NWU position in m,
    (N, 4) FLU-in-NWU quaternion xyzw)."""
    pos = np.stack([x_m, -y_m, -z_m], axis=-1)
    return pos, quat_xyzw_from_euler_zyx(roll_rad, -pitch_rad, -yaw_rad)


def ee_pose_flu(
    px_m: np.ndarray,
    py_m: np.ndarray,
    pz_m: np.ndarray,
    yaw_rad: np.ndarray,
    base_offset_flu_m: tuple[float, float, float],
) -> tuple[np.ndarray, np.ndarray]:
    """End-effector position (manipulator base, FRD axes) and yaw about the base's
    z (down) -> ((N, 3) position in base_link FLU in m, (N, 4) quaternion xyzw)."""
    ox, oy, oz = base_offset_flu_m
    pos = np.stack([px_m + ox, -py_m + oy, -pz_m + oz], axis=-1)
    zeros = np.zeros_like(yaw_rad)
    return pos, quat_xyzw_from_euler_zyx(zeros, zeros, -yaw_rad)


def quats_xyzw_from_euler_zyx(
    roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike
) -> FloatArray:
    """(N, 4) (or (4,)) quaternions (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll), rad,
    from anything array-like (`quat_xyzw_from_euler_zyx` on float arrays)."""
    return quat_xyzw_from_euler_zyx(
        *(np.asarray(a, dtype=np.float64) for a in (roll_rad, pitch_rad, yaw_rad))
    )


def euler_zyx_from_quats_xyzw(q_xyzw: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(roll, pitch, yaw) arrays in rad of quaternion(s) (x, y, z, w), normalised first;
    pitch in [-pi/2, pi/2], roll and yaw in [-pi, pi]."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def quat_enu_flu_from_ned_frd(q_ned_frd_xyzw: ArrayLike) -> FloatArray:
    """Body attitude quaternion(s) FRD-in-NED -> FLU-in-ENU (ROS `base_link` in `map`),
    with w >= 0 (q and -q are the same rotation)."""
    q = quat_multiply_xyzw(quat_multiply_xyzw(_Q_ENU_NED, q_ned_frd_xyzw), _Q_FRD_FLU)
    return np.where(q[..., 3:] < 0.0, -q, q)


def quat_ned_frd_from_enu_flu(q_enu_flu_xyzw: ArrayLike) -> FloatArray:
    """Body attitude quaternion(s) FLU-in-ENU -> FRD-in-NED (the wire's frames)."""
    # both fixed rotations are half turns, each its own inverse: the same product
    return quat_enu_flu_from_ned_frd(q_enu_flu_xyzw)


def quat_enu_flu_from_euler_ned(
    roll_rad: ArrayLike, pitch_rad: ArrayLike, yaw_rad: ArrayLike
) -> FloatArray:
    """Wire attitude (ZYX Euler angles, rad, FRD in NED) -> FLU-in-ENU quaternion(s) xyzw."""
    return quat_enu_flu_from_ned_frd(quats_xyzw_from_euler_zyx(roll_rad, pitch_rad, yaw_rad))


def euler_ned_from_quat_enu_flu(
    q_enu_flu_xyzw: ArrayLike,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """FLU-in-ENU quaternion(s) xyzw -> wire attitude (roll, pitch, yaw) in rad, FRD in NED."""
    return euler_zyx_from_quats_xyzw(quat_ned_frd_from_enu_flu(q_enu_flu_xyzw))
