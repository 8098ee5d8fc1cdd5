"""The cascaded flight controller: position PID (NED) -> thrust and attitude -> body torque.

Outer loop: the position error, its rate and its integral give a desired
acceleration (plus the reference's own acceleration as feed-forward); the
force the vehicle must make is m (a - g) plus any known external force on it
fed forward (the manipulator's push against a wall). The thrust acts along
-z FRD, so that force fixes the body z axis; the yaw reference fixes the
rest of the desired attitude. Inner loop: a PD on SO(3) (Lee, Leok and
McClamroch's attitude error) gives the body torque, scaled by the inertia.
Gains are natural frequencies and damping ratios (`airobots.control.gains`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from airobots.control.gains import AttitudeGains, PositionGains
from airobots.frozen import fast_init
from airobots.models import vec3
from airobots.models.vec3 import Mat3, Vec3

FloatArray = npt.NDArray[np.float64]
GRAVITY_M_S2 = 9.81
E3: Vec3 = vec3.E3
RATE_SMOOTHING = 0.3  # first-order smoothing of the desired rate per period (1 = none)
MIN_THRUST_FRACTION = 0.2  # of the weight: never command a dive through zero thrust

# Everything here is plain Python floats (models/vec3.py): a period is tens of
# microseconds, and the bits do not depend on the CPU's BLAS or SIMD kernels.


@fast_init
@dataclass(frozen=True, slots=True)
class VehicleEstimate:
    """What the ground station knows of the vehicle (world NED, body FRD)."""

    pos_ned_m: Vec3
    vel_ned_mps: Vec3
    rot_ned_frd: Mat3  # body-to-world rotation, rows
    omega_frd_rad_s: Vec3


@fast_init
@dataclass(frozen=True, slots=True)
class Reference:
    """Where the vehicle should be: position, velocity, acceleration (NED) and yaw."""

    pos_ned_m: Vec3
    vel_ned_mps: Vec3 = vec3.ZERO
    acc_ned_mps2: Vec3 = vec3.ZERO
    yaw_rad: float = 0.0


@fast_init
@dataclass(frozen=True, slots=True)
class BodyCommand:
    """The controller's output: fan thrust along -z FRD and body torque."""

    thrust_n: float
    torque_frd_nm: Vec3
    rot_desired_ned_frd: Mat3

    @property
    def force_frd_n(self) -> Vec3:
        """The commanded force in body FRD (N), the thrust upward = negative z."""
        return (0.0, 0.0, -self.thrust_n)


def vee(m: Mat3 | FloatArray) -> Vec3:
    """The vector of a skew-symmetric matrix."""
    return (float(m[2][1]), float(m[0][2]), float(m[1][0]))


def attitude_from_force(force_ned_n: Vec3 | FloatArray, yaw_rad: float) -> Mat3:
    """Desired body-to-world rotation: -z along `force_ned_n` (N, NED), heading `yaw_rad`."""
    f = vec3.vec(force_ned_n)
    norm = vec3.norm(f)
    b3 = (-f[0] / norm, -f[1] / norm, -f[2] / norm) if norm > 1e-9 else E3
    heading = (math.cos(yaw_rad), math.sin(yaw_rad), 0.0)
    b2 = vec3.cross(b3, heading)
    b2_norm = vec3.norm(b2)
    if b2_norm < 1e-6:  # thrust horizontal along the heading: keep any consistent frame
        b2 = vec3.cross(b3, (-math.sin(yaw_rad), math.cos(yaw_rad), 0.0))
        b2_norm = vec3.norm(b2)
    b2 = (b2[0] / b2_norm, b2[1] / b2_norm, b2[2] / b2_norm)
    b1 = vec3.cross(b2, b3)
    return vec3.from_columns(b1, b2, b3)


def attitude_error(rot: Mat3 | FloatArray, rot_desired: Mat3 | FloatArray) -> Vec3:
    """SO(3) attitude error e_R = vee(R_d^T R - R^T R_d) / 2 (rad for small errors, body frame)."""
    e = vec3.skew_vee(vec3.mat(rot_desired), vec3.mat(rot))
    return (0.5 * e[0], 0.5 * e[1], 0.5 * e[2])


def attitude_torque(
    rot: Mat3 | FloatArray,
    omega_frd_rad_s: Vec3 | FloatArray,
    rot_desired: Mat3 | FloatArray,
    gains: AttitudeGains,
    inertia_kg_m2: Vec3 | FloatArray,
    omega_desired_rad_s: Vec3 | FloatArray | None = None,
) -> Vec3:
    """Body torque (N m, FRD) of the attitude PD: -J (wn^2 e_R + 2 zeta wn e_w) + w x J w.

    e_w = w - R^T R_d w_d: the rate error against the desired attitude's own
    rate `omega_desired_rad_s` (rad/s, desired body frame; None = 0).
    """
    r = vec3.mat(rot)
    r_d = vec3.mat(rot_desired)
    w0, w1, w2 = w = vec3.vec(omega_frd_rad_s)
    j0, j1, j2 = vec3.vec(inertia_kg_m2)
    wn_rp, wn_y = gains.roll_pitch_wn_rad_s, gains.yaw_wn_rad_s
    z_rp, z_y = gains.roll_pitch_zeta, gains.yaw_zeta
    e = vec3.skew_vee(r_d, r)  # attitude_error, inlined
    e_r = (0.5 * e[0], 0.5 * e[1], 0.5 * e[2])
    e_w = w
    if omega_desired_rad_s is not None:
        d = vec3.mat_t_vec(r, vec3.mat_vec(r_d, vec3.vec(omega_desired_rad_s)))
        e_w = (w0 - d[0], w1 - d[1], w2 - d[2])
    # w x J w
    jw0, jw1, jw2 = j0 * w0, j1 * w1, j2 * w2
    return (
        -j0 * (wn_rp**2 * e_r[0] + 2.0 * z_rp * wn_rp * e_w[0]) + (w1 * jw2 - w2 * jw1),
        -j1 * (wn_rp**2 * e_r[1] + 2.0 * z_rp * wn_rp * e_w[1]) + (w2 * jw0 - w0 * jw2),
        -j2 * (wn_y**2 * e_r[2] + 2.0 * z_y * wn_y * e_w[2]) + (w0 * jw1 - w1 * jw0),
    )


def limit_tilt(force_ned_n: Vec3 | FloatArray, max_tilt_rad: float, min_up_n: float) -> Vec3:
    """Clamp a thrust vector (N, NED) to at least `min_up_n` up and `max_tilt_rad` tilt."""
    fx, fy, fz = vec3.vec(force_ned_n)
    up = max(-fz, min_up_n)
    h_norm = math.sqrt(fx * fx + fy * fy)
    h_max = up * math.tan(max_tilt_rad)
    if h_norm > h_max:
        k = h_max / h_norm
        fx, fy = fx * k, fy * k
    return (fx, fy, -up)


class FlightController:
    """Position and attitude loops with the position integrator's state."""

    def __init__(
        self,
        position: PositionGains,
        attitude: AttitudeGains,
        mass_kg: float,
        inertia_kg_m2: tuple[float, float, float],
        thrust_max_n: float,
        gravity_m_s2: float = GRAVITY_M_S2,
    ) -> None:
        self.position = position
        self.attitude = attitude
        self.mass_kg = mass_kg
        self.inertia_kg_m2: Vec3 = vec3.vec(inertia_kg_m2)
        self.thrust_max_n = thrust_max_n
        self.gravity_m_s2 = gravity_m_s2
        wn = (position.horizontal_wn_rad_s,) * 2 + (position.vertical_wn_rad_s,)
        zeta = (position.horizontal_zeta,) * 2 + (position.vertical_zeta,)
        self.kp_per_s2: Vec3 = (wn[0] ** 2, wn[1] ** 2, wn[2] ** 2)
        self.kd_per_s: Vec3 = (
            2.0 * zeta[0] * wn[0],
            2.0 * zeta[1] * wn[1],
            2.0 * zeta[2] * wn[2],
        )
        self.ki_per_s3: Vec3 = vec3.scale(self.kp_per_s2, position.integral_per_s)
        self.reset()

    def reset(self) -> None:
        """Forget the position integral and the desired attitude's rate."""
        self.integral_m_s2: Vec3 = vec3.ZERO
        self._last_rot_d: Mat3 | None = None
        self._omega_d: Vec3 = vec3.ZERO

    def desired_acceleration(
        self, state: VehicleEstimate, ref: Reference, dt_s: float, integrate: bool = True
    ) -> Vec3:
        """Desired acceleration (m/s^2, NED): PID on position plus the reference's feed-forward."""
        rp, sp = vec3.vec(ref.pos_ned_m), vec3.vec(state.pos_ned_m)
        err = (rp[0] - sp[0], rp[1] - sp[1], rp[2] - sp[2])
        if integrate:
            # integrate only near the reference: a step or a lag would wind it up
            band = self.position.integral_band_m
            limit = self.position.integral_limit_m_s2
            ki, i = self.ki_per_s3, self.integral_m_s2
            # vec3.clip, inlined (100 Hz path)
            self.integral_m_s2 = (
                min(max(i[0] + ki[0] * err[0] * float(abs(err[0]) < band) * dt_s, -limit), limit),
                min(max(i[1] + ki[1] * err[1] * float(abs(err[1]) < band) * dt_s, -limit), limit),
                min(max(i[2] + ki[2] * err[2] * float(abs(err[2]) < band) * dt_s, -limit), limit),
            )
        kp, kd, i = self.kp_per_s2, self.kd_per_s, self.integral_m_s2
        rv, sv, ra = vec3.vec(ref.vel_ned_mps), vec3.vec(state.vel_ned_mps), ref.acc_ned_mps2
        ax = kp[0] * err[0] + kd[0] * (rv[0] - sv[0]) + i[0] + ra[0]
        ay = kp[1] * err[1] + kd[1] * (rv[1] - sv[1]) + i[1] + ra[1]
        az = kp[2] * err[2] + kd[2] * (rv[2] - sv[2]) + i[2] + ra[2]
        horizontal = math.sqrt(ax * ax + ay * ay)
        if horizontal > self.position.max_accel_m_s2:
            k = self.position.max_accel_m_s2 / horizontal
            ax, ay = ax * k, ay * k
        return (float(ax), float(ay), float(az))

    def update(
        self,
        state: VehicleEstimate,
        ref: Reference,
        dt_s: float,
        external_force_ned_n: Vec3 | None = None,
        external_torque_frd_nm: Vec3 | None = None,
        integrate: bool = True,
    ) -> BodyCommand:
        """One control period: thrust (N) and body torque (N m) for the reference.

        `external_force_ned_n` (N, NED) and `external_torque_frd_nm` (N m, FRD)
        are what the vehicle must make on top of its own weight, acceleration
        and attitude control: the feed-forward that holds it against the tool.
        """
        acc = self.desired_acceleration(state, ref, dt_s, integrate)
        m, g = self.mass_kg, self.gravity_m_s2
        fx, fy, fz = m * acc[0], m * acc[1], m * (acc[2] - g)
        if external_force_ned_n is not None:
            e = vec3.vec(external_force_ned_n)
            fx, fy, fz = fx + e[0], fy + e[1], fz + e[2]
        # limit_tilt, attitude_from_force and attitude_torque written out below (the same
        # operations in the same order; the functions above are the reference): their
        # calls and vec3 helpers were most of this 100 Hz method
        up = max(-fz, MIN_THRUST_FRACTION * m * g)
        h_norm = math.sqrt(fx * fx + fy * fy)
        h_max = up * math.tan(self.position.max_tilt_rad)
        if h_norm > h_max:
            k = h_max / h_norm
            fx, fy = fx * k, fy * k
        fz = -up
        # the desired attitude: -z along the force, heading the reference's yaw
        norm = math.sqrt(fx * fx + fy * fy + fz * fz)
        b30, b31, b32 = (-fx / norm, -fy / norm, -fz / norm) if norm > 1e-9 else E3
        yaw = ref.yaw_rad
        h0, h1 = math.cos(yaw), math.sin(yaw)
        b20, b21, b22 = b31 * 0.0 - b32 * h1, b32 * h0 - b30 * 0.0, b30 * h1 - b31 * h0
        b2_norm = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
        if b2_norm < 1e-6:  # thrust horizontal along the heading: keep any consistent frame
            h0, h1 = -math.sin(yaw), math.cos(yaw)
            b20, b21, b22 = b31 * 0.0 - b32 * h1, b32 * h0 - b30 * 0.0, b30 * h1 - b31 * h0
            b2_norm = math.sqrt(b20 * b20 + b21 * b21 + b22 * b22)
        b20, b21, b22 = b20 / b2_norm, b21 / b2_norm, b22 / b2_norm
        b10, b11, b12 = b21 * b32 - b22 * b31, b22 * b30 - b20 * b32, b20 * b31 - b21 * b30
        rot_d: Mat3 = ((b10, b20, b30), (b11, b21, b31), (b12, b22, b32))
        # the desired attitude's own rate, smoothed, so the inner loop does not lag a turn
        o = self._omega_d
        if self._last_rot_d is not None and dt_s > 0:
            e = vec3.skew_vee(self._last_rot_d, rot_d)
            k = 1.0 / (2.0 * dt_s)
            o = self._omega_d = (
                o[0] + RATE_SMOOTHING * (e[0] * k - o[0]),
                o[1] + RATE_SMOOTHING * (e[1] * k - o[1]),
                o[2] + RATE_SMOOTHING * (e[2] * k - o[2]),
            )
        self._last_rot_d = rot_d
        rot = vec3.mat(state.rot_ned_frd)
        # only the part of the force along the current thrust axis (column 2) is made now
        along = fx * rot[0][2] + fy * rot[1][2] + fz * rot[2][2]
        thrust = min(max(-along, 0.0), self.thrust_max_n)
        # attitude_torque with the desired rate o
        w0, w1, w2 = vec3.vec(state.omega_frd_rad_s)
        j0, j1, j2 = self.inertia_kg_m2
        att = self.attitude
        wn_rp, wn_y = att.roll_pitch_wn_rad_s, att.yaw_wn_rad_s
        z_rp, z_y = att.roll_pitch_zeta, att.yaw_zeta
        e = vec3.skew_vee(rot_d, rot)
        v0 = b10 * o[0] + b20 * o[1] + b30 * o[2]  # R_d w_d
        v1 = b11 * o[0] + b21 * o[1] + b31 * o[2]
        v2 = b12 * o[0] + b22 * o[1] + b32 * o[2]
        r0, r1, r2 = rot
        ew0 = w0 - (r0[0] * v0 + r1[0] * v1 + r2[0] * v2)  # w - R^T R_d w_d
        ew1 = w1 - (r0[1] * v0 + r1[1] * v1 + r2[1] * v2)
        ew2 = w2 - (r0[2] * v0 + r1[2] * v1 + r2[2] * v2)
        jw0, jw1, jw2 = j0 * w0, j1 * w1, j2 * w2  # w x J w
        torque = (
            -j0 * (wn_rp**2 * (0.5 * e[0]) + 2.0 * z_rp * wn_rp * ew0) + (w1 * jw2 - w2 * jw1),
            -j1 * (wn_rp**2 * (0.5 * e[1]) + 2.0 * z_rp * wn_rp * ew1) + (w2 * jw0 - w0 * jw2),
            -j2 * (wn_y**2 * (0.5 * e[2]) + 2.0 * z_y * wn_y * ew2) + (w0 * jw1 - w1 * jw0),
        )
        if external_torque_frd_nm is not None:
            t = vec3.vec(external_torque_frd_nm)
            torque = (torque[0] + t[0], torque[1] + t[1], torque[2] + t[2])
        return BodyCommand(thrust, torque, rot_d)
