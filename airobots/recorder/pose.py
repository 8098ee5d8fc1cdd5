"""Wire attitude (NED world, FRD body, ZYX Euler) to the log's z-up frames, vectorized.

The log shows the world as the simulator's NWU (z up) and the body as FLU,
since Foxglove and Rerun draw z up. Flipping y and z of both frames
(M = diag(1, -1, -1)) turns R_ned_frd(roll, pitch, yaw) into
M R M = Rz(-yaw) Ry(-pitch) Rx(roll): the same ZYX chain with pitch and yaw
negated.
"""

from __future__ import annotations

import numpy as np

from airobots.models.frames import quats_xyzw_from_euler_zyx


def quat_xyzw_from_euler_zyx(
    roll_rad: np.ndarray, pitch_rad: np.ndarray, yaw_rad: np.ndarray
) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w) of R = Rz(yaw) Ry(pitch) Rx(roll), angles in rad."""
    return quats_xyzw_from_euler_zyx(roll_rad, pitch_rad, yaw_rad)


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
