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
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from airobots.control.gains import AttitudeGains, PositionGains

FloatArray = npt.NDArray[np.float64]
GRAVITY_M_S2 = 9.81
E3 = np.array([0.0, 0.0, 1.0])
RATE_SMOOTHING = 0.3  # first-order smoothing of the desired rate per period (1 = none)
MIN_THRUST_FRACTION = 0.2  # of the weight: never command a dive through zero thrust


def _zeros3() -> FloatArray:
    return np.zeros(3)


@dataclass(frozen=True, slots=True)
class VehicleState:
    """What the ground station knows of the vehicle (world NED, body FRD)."""

    pos_ned_m: FloatArray
    vel_ned_mps: FloatArray
    rot_ned_frd: FloatArray  # body-to-world rotation (3, 3)
    omega_frd_rad_s: FloatArray


@dataclass(frozen=True, slots=True)
class Reference:
    """Where the vehicle should be: position, velocity, acceleration (NED) and yaw."""

    pos_ned_m: FloatArray
    vel_ned_mps: FloatArray = field(default_factory=_zeros3)
    acc_ned_mps2: FloatArray = field(default_factory=_zeros3)
    yaw_rad: float = 0.0


@dataclass(frozen=True, slots=True)
class BodyCommand:
    """The controller's output: fan thrust along -z FRD and body torque."""

    thrust_n: float
    torque_frd_nm: FloatArray
    rot_desired_ned_frd: FloatArray

    @property
    def force_frd_n(self) -> FloatArray:
        """The commanded force in body FRD (N): the thrust, upward = negative z."""
        return np.array([0.0, 0.0, -self.thrust_n])


def vee(m: FloatArray) -> FloatArray:
    """The vector of a skew-symmetric matrix."""
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def attitude_from_force(force_ned_n: FloatArray, yaw_rad: float) -> FloatArray:
    """Desired body-to-world rotation: -z along `force_ned_n` (N, NED), heading `yaw_rad`."""
    norm = float(np.linalg.norm(force_ned_n))
    b3 = -force_ned_n / norm if norm > 1e-9 else E3.copy()
    heading = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    b2 = np.cross(b3, heading)
    b2_norm = float(np.linalg.norm(b2))
    if b2_norm < 1e-6:  # thrust horizontal along the heading: keep any consistent frame
        b2 = np.cross(b3, np.array([-math.sin(yaw_rad), math.cos(yaw_rad), 0.0]))
        b2_norm = float(np.linalg.norm(b2))
    b2 = b2 / b2_norm
    b1 = np.cross(b2, b3)
    return np.column_stack((b1, b2, b3))


def attitude_error(rot: FloatArray, rot_desired: FloatArray) -> FloatArray:
    """SO(3) attitude error e_R = vee(R_d^T R - R^T R_d) / 2 (rad for small errors, body frame)."""
    return 0.5 * vee(rot_desired.T @ rot - rot.T @ rot_desired)


def attitude_torque(
    rot: FloatArray,
    omega_frd_rad_s: FloatArray,
    rot_desired: FloatArray,
    gains: AttitudeGains,
    inertia_kg_m2: FloatArray,
    omega_desired_rad_s: FloatArray | None = None,
) -> FloatArray:
    """Body torque (N m, FRD) of the attitude PD: -J (wn^2 e_R + 2 zeta wn e_w) + w x J w.

    e_w = w - R^T R_d w_d: the rate error against the desired attitude's own
    rate `omega_desired_rad_s` (rad/s, desired body frame; None = 0).
    """
    wn = np.array([gains.roll_pitch_wn_rad_s, gains.roll_pitch_wn_rad_s, gains.yaw_wn_rad_s])
    zeta = np.array([gains.roll_pitch_zeta, gains.roll_pitch_zeta, gains.yaw_zeta])
    e_r = attitude_error(rot, rot_desired)
    e_w = omega_frd_rad_s
    if omega_desired_rad_s is not None:
        e_w = omega_frd_rad_s - rot.T @ rot_desired @ omega_desired_rad_s
    j_omega = inertia_kg_m2 * omega_frd_rad_s
    return np.asarray(
        -inertia_kg_m2 * (wn**2 * e_r + 2.0 * zeta * wn * e_w) + np.cross(omega_frd_rad_s, j_omega)
    )


def limit_tilt(force_ned_n: FloatArray, max_tilt_rad: float, min_up_n: float) -> FloatArray:
    """Clamp a thrust vector (N, NED) to at least `min_up_n` up and `max_tilt_rad` tilt."""
    up = max(-float(force_ned_n[2]), min_up_n)
    horizontal = force_ned_n[:2]
    h_norm = float(np.linalg.norm(horizontal))
    h_max = up * math.tan(max_tilt_rad)
    if h_norm > h_max:
        horizontal = horizontal * (h_max / h_norm)
    return np.array([horizontal[0], horizontal[1], -up])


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
        self.inertia_kg_m2 = np.asarray(inertia_kg_m2, dtype=np.float64)
        self.thrust_max_n = thrust_max_n
        self.gravity_m_s2 = gravity_m_s2
        wn = np.array([position.horizontal_wn_rad_s] * 2 + [position.vertical_wn_rad_s])
        zeta = np.array([position.horizontal_zeta] * 2 + [position.vertical_zeta])
        self.kp_per_s2 = wn**2
        self.kd_per_s = 2.0 * zeta * wn
        self.ki_per_s3 = position.integral_per_s * self.kp_per_s2
        self.reset()

    def reset(self) -> None:
        """Forget the position integral and the desired attitude's rate."""
        self.integral_m_s2 = np.zeros(3)
        self._last_rot_d: FloatArray | None = None
        self._omega_d = np.zeros(3)

    def desired_acceleration(
        self, state: VehicleState, ref: Reference, dt_s: float, integrate: bool = True
    ) -> FloatArray:
        """Desired acceleration (m/s^2, NED): PID on position plus the reference's feed-forward."""
        err = ref.pos_ned_m - state.pos_ned_m
        if integrate:
            # integrate only near the reference: a step or a lag would wind it up
            near = np.abs(err) < self.position.integral_band_m
            limit = self.position.integral_limit_m_s2
            self.integral_m_s2 = np.clip(
                self.integral_m_s2 + self.ki_per_s3 * err * near * dt_s, -limit, limit
            )
        acc = (
            self.kp_per_s2 * err
            + self.kd_per_s * (ref.vel_ned_mps - state.vel_ned_mps)
            + self.integral_m_s2
            + ref.acc_ned_mps2
        )
        horizontal = float(np.linalg.norm(acc[:2]))
        if horizontal > self.position.max_accel_m_s2:
            acc[:2] *= self.position.max_accel_m_s2 / horizontal
        return np.asarray(acc)

    def update(
        self,
        state: VehicleState,
        ref: Reference,
        dt_s: float,
        external_force_ned_n: FloatArray | None = None,
        external_torque_frd_nm: FloatArray | None = None,
        integrate: bool = True,
    ) -> BodyCommand:
        """One control period: thrust (N) and body torque (N m) for the reference.

        `external_force_ned_n` (N, NED) and `external_torque_frd_nm` (N m, FRD)
        are what the vehicle must make on top of its own weight, acceleration
        and attitude control: the feed-forward that holds it against the tool.
        """
        acc = self.desired_acceleration(state, ref, dt_s, integrate)
        force = self.mass_kg * (acc - self.gravity_m_s2 * E3)
        if external_force_ned_n is not None:
            force = force + external_force_ned_n
        force = limit_tilt(
            force,
            self.position.max_tilt_rad,
            MIN_THRUST_FRACTION * self.mass_kg * self.gravity_m_s2,
        )
        rot_d = attitude_from_force(force, ref.yaw_rad)
        # the desired attitude's own rate, smoothed, so the inner loop does not lag a turn
        if self._last_rot_d is not None and dt_s > 0:
            raw = vee(self._last_rot_d.T @ rot_d - rot_d.T @ self._last_rot_d) / (2.0 * dt_s)
            self._omega_d = self._omega_d + RATE_SMOOTHING * (raw - self._omega_d)
        self._last_rot_d = rot_d
        body_z = state.rot_ned_frd[:, 2]
        # only the part of the force along the current thrust axis is made now
        thrust = float(np.clip(-force @ body_z, 0.0, self.thrust_max_n))
        torque = attitude_torque(
            state.rot_ned_frd,
            state.omega_frd_rad_s,
            rot_d,
            self.attitude,
            self.inertia_kg_m2,
            self._omega_d,
        )
        if external_torque_frd_nm is not None:
            torque = torque + external_torque_frd_nm
        return BodyCommand(thrust, torque, rot_d)
