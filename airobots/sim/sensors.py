"""Simulated sensors: the pose sensor behind POSE and MSTATE positions, the rate gyro behind OMEGA.

Pose sensor: PyBullet integrates semi-implicitly (symplectic Euler): at a
physics step h, `v' = v + a h` then `x' = x + v' h`. Its positions therefore
lead its velocities by half a step; under a constant acceleration a, from
x0 and v0 stored at t = 0, `x_n = x0 + v0 t + a t^2 / 2 + (a t - v0) h / 2`
while `v_n = v0 + a t`. This is the staggered-time (leapfrog) reading of
the same scheme: the positions belong to t + h/2. The sensor reads the
state at the period's instant t as `x - v h / 2` (attitude likewise: turned
back by the body rate times h/2), which is exact for constant acceleration
and second order in h in general, and `to_internal` is its inverse, so a
state put with `set_state` reads back as given. It is what lets the physics
run at 1 kHz while a half-second free fall stays on `z0 + g t^2 / 2` to
rounding (plain 1 kHz positions are off by `g h t / 2` = 2.45 mm there).

The gyro follows Kalibr's IMU noise model (continuous-time densities of the
vehicle file's `[gyro]` table): at a sample period dt the white noise has a
standard deviation `noise_density / sqrt(dt)` and the bias walks by
`bias_random_walk * sqrt(dt)` per sample. Both are off (0) by default. The
generator is seeded from the vehicle file, so runs repeat bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from airobots.codecs import Omega
from airobots.models.vehicle import GyroParams

OMEGA_CENTRE = 512
OMEGA_MAX = 1024

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def _quat_mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product a * b of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def turn_quat(quat_xyzw: Quat, rate_world_rad_s: Sequence[float], dt_s: float) -> Quat:
    """The orientation turned by a world-frame rate (rad/s) over dt_s (s, may be negative)."""
    wx, wy, wz = rate_world_rad_s
    angle = math.sqrt(wx * wx + wy * wy + wz * wz) * dt_s
    if angle == 0.0:
        return quat_xyzw
    s = math.sin(0.5 * angle) / (angle / dt_s)
    return _quat_mul((wx * s, wy * s, wz * s, math.cos(0.5 * angle)), quat_xyzw)


def _advance(
    position_m: Sequence[float],
    quat_xyzw: Quat,
    velocity_m_s: Sequence[float],
    rate_world_rad_s: Sequence[float],
    dt_s: float,
) -> tuple[Vec3, Quat]:
    """(position, quaternion) moved on by dt_s (s, may be negative) at constant rates."""
    return (
        (
            position_m[0] + velocity_m_s[0] * dt_s,
            position_m[1] + velocity_m_s[1] * dt_s,
            position_m[2] + velocity_m_s[2] * dt_s,
        ),
        turn_quat(quat_xyzw, rate_world_rad_s, dt_s),
    )


class PoseSensor:
    """Position and attitude at the period's instant from PyBullet's staggered state (see above)."""

    def __init__(self, physics_step_s: float) -> None:
        self.half_step_s = 0.5 * physics_step_s

    def read(
        self,
        position_m: Sequence[float],
        quat_xyzw: Quat,
        velocity_m_s: Sequence[float],
        rate_world_rad_s: Sequence[float],
    ) -> tuple[Vec3, Quat]:
        """(position, quaternion) at t from the simulator's (positions at t + h/2, velocities)."""
        # `_advance` by -h/2, inlined (the same operations in the same order): 100 Hz path
        dt_s = -self.half_step_s
        px, py, pz = position_m
        vx, vy, vz = velocity_m_s
        position = (px + vx * dt_s, py + vy * dt_s, pz + vz * dt_s)
        wx, wy, wz = rate_world_rad_s
        angle = math.sqrt(wx * wx + wy * wy + wz * wz) * dt_s
        if angle == 0.0:
            return position, quat_xyzw
        k = math.sin(0.5 * angle) / (angle / dt_s)
        ax, ay, az, aw = wx * k, wy * k, wz * k, math.cos(0.5 * angle)
        bx, by, bz, bw = quat_xyzw
        return position, (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        )

    def to_internal(
        self,
        position_m: Sequence[float],
        quat_xyzw: Quat,
        velocity_m_s: Sequence[float],
        rate_world_rad_s: Sequence[float],
    ) -> tuple[Vec3, Quat]:
        """The inverse of `read`: the simulator's state whose reading is the given one."""
        return _advance(position_m, quat_xyzw, velocity_m_s, rate_world_rad_s, self.half_step_s)

    def joint(self, position: float, rate: float) -> float:
        """A joint coordinate (m or rad) at t from its value at t + h/2 and its rate."""
        return position - rate * self.half_step_s


def attitude_ned_and_matrix(
    quat_xyzw_nwu_flu: Quat,
) -> tuple[float, float, float, tuple[float, ...]]:
    """Wire (roll, pitch, yaw) in rad and the row-major NWU<-FLU matrix of a body quaternion.

    The scalar form of `frames.attitude_ned_from_nwu_quat` (ZYX of `M R M`,
    M = diag(1, -1, -1)) for the 100 Hz path, where numpy's per-call cost
    dominates; tests/sim check that both agree.
    """
    x, y, z, w = quat_xyzw_nwu_flu
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    m = (
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - z * w),
        2.0 * (x * z + y * w),
        2.0 * (x * y + z * w),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - x * w),
        2.0 * (x * z - y * w),
        2.0 * (y * z + x * w),
        1.0 - 2.0 * (x * x + y * y),
    )
    # in NED/FRD: r[2][0] = -m[6], r[2][1] = m[7], r[2][2] = m[8], r[1][0] = -m[3],
    # r[0][0] = m[0], r[0][1] = -m[1], r[1][1] = m[4]
    sp = max(-1.0, min(1.0, m[6]))
    pitch = math.asin(sp)
    if abs(sp) < 1.0 - 1e-12:
        roll = math.atan2(m[7], m[8])
        yaw = math.atan2(-m[3], m[0])
    else:
        roll = 0.0
        yaw = math.atan2(m[1], m[4])
    return roll, pitch, yaw, m


class Gyro:
    """Body-rate gyro (FRD, rad/s) with optional white noise and bias random walk."""

    def __init__(self, params: GyroParams, sample_period_ns: int) -> None:
        self.params = params
        self._dt_s = sample_period_ns * 1e-9
        self.reset()

    def reset(self) -> None:
        """Restart the noise generator from its seed and zero the bias."""
        self._rng = np.random.default_rng(self.params.seed)
        self.bias_rad_s: NDArray[np.float64] = np.zeros(3)

    def sample(self, rate_frd_rad_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """One measurement in rad/s (FRD) of the true body rate `rate_frd_rad_s`."""
        p = self.params
        measured = np.asarray(rate_frd_rad_s, dtype=np.float64)
        if p.bias_random_walk_rad_s2_sqrt_hz > 0.0:
            step = p.bias_random_walk_rad_s2_sqrt_hz * math.sqrt(self._dt_s)
            self.bias_rad_s = self.bias_rad_s + step * self._rng.standard_normal(3)
            measured = measured + self.bias_rad_s
        if p.noise_density_rad_s_sqrt_hz > 0.0:
            sigma = p.noise_density_rad_s_sqrt_hz / math.sqrt(self._dt_s)
            measured = measured + sigma * self._rng.standard_normal(3)
        return measured

    @property
    def noiseless(self) -> bool:
        """True when both noise densities are 0: a sample is the true rate."""
        p = self.params
        return p.noise_density_rad_s_sqrt_hz <= 0.0 and p.bias_random_walk_rad_s2_sqrt_hz <= 0.0

    def to_counts(
        self, rate_frd_rad_s: Sequence[float] | NDArray[np.float64]
    ) -> tuple[int, int, int]:
        """OMEGA counts of a rate: v = 512 + omega * 512 / omega_fs, rounded, clamped to 0..1024."""
        scale = OMEGA_CENTRE / self.params.omega_fs_rad_s
        floor = math.floor
        x = floor(OMEGA_CENTRE + float(rate_frd_rad_s[0]) * scale + 0.5)
        y = floor(OMEGA_CENTRE + float(rate_frd_rad_s[1]) * scale + 0.5)
        z = floor(OMEGA_CENTRE + float(rate_frd_rad_s[2]) * scale + 0.5)
        return (
            min(OMEGA_MAX, max(0, x)),
            min(OMEGA_MAX, max(0, y)),
            min(OMEGA_MAX, max(0, z)),
        )

    def measure(self, rate_frd_rad_s: Vec3, timestamp: int) -> Omega:
        """The OMEGA packet of one sample of the true body rate (FRD, rad/s)."""
        if self.noiseless:  # no numpy round trip on the 100 Hz path
            return self.omega_packet(rate_frd_rad_s, timestamp)
        return self.omega_packet(self.sample(np.asarray(rate_frd_rad_s)), timestamp)

    def omega_packet(
        self, rate_frd_rad_s: Sequence[float] | NDArray[np.float64], timestamp: int
    ) -> Omega:
        """The OMEGA packet of one (already sampled) measurement."""
        vx, vy, vz = self.to_counts(rate_frd_rad_s)
        return Omega(vx, vy, vz, timestamp)
