"""The cascaded controller against closed forms and a rigid body of our own."""

from __future__ import annotations

import math

import numpy as np
import pytest
from rigid_body_model import RigidBody

from airobots.codecs.packets import Wrench
from airobots.control.flight_controller import (
    FlightController,
    Reference,
    VehicleEstimate,
    attitude_error,
    attitude_from_force,
    attitude_torque,
    limit_tilt,
)
from airobots.control.gains import AttitudeGains, PositionGains, load_gains
from airobots.models.frames import euler_zyx_to_matrix, matrix_to_euler_zyx
from airobots.models.vehicle import load_vehicle

G = 9.81


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def gains():
    return load_gains()


def _level_state(pos=(0.0, 0.0, -1.0)) -> VehicleEstimate:
    return VehicleEstimate(np.array(pos), np.zeros(3), np.eye(3), np.zeros(3))


def _controller(gains, vehicle, position: PositionGains | None = None) -> FlightController:
    return FlightController(
        position or gains.position,
        gains.attitude,
        vehicle.body.mass_kg,
        vehicle.body.inertia_kg_m2,
        vehicle.aero.thrust_max_n,
    )


def test_hover_at_the_reference_is_weight_and_no_torque(gains, vehicle) -> None:
    ctl = _controller(gains, vehicle)
    cmd = ctl.update(_level_state(), Reference(np.array([0.0, 0.0, -1.0])), 0.01)
    assert cmd.thrust_n == pytest.approx(vehicle.body.mass_kg * G, rel=1e-12)
    assert np.allclose(cmd.torque_frd_nm, 0.0, atol=1e-12)
    assert np.allclose(cmd.force_frd_n, [0, 0, -vehicle.body.mass_kg * G])


def test_external_force_is_fed_forward(gains, vehicle) -> None:
    ctl = _controller(gains, vehicle)
    push = np.array([0.0, 0.0, -2.0])  # the vehicle must also lift 2 N
    cmd = ctl.update(_level_state(), Reference(np.array([0.0, 0.0, -1.0])), 0.01, push)
    assert cmd.thrust_n == pytest.approx(vehicle.body.mass_kg * G + 2.0, rel=1e-12)


def test_desired_attitude_tilts_the_thrust_towards_the_force() -> None:
    # forward (north) force of 3 N on 17.66 N of weight: nose down by atan(3/17.66)
    weight = 1.8 * G
    rot = attitude_from_force(np.array([3.0, 0.0, -weight]), 0.0)
    roll, pitch, yaw = matrix_to_euler_zyx(rot)
    assert pitch == pytest.approx(-math.atan2(3.0, weight), abs=1e-12)
    assert roll == pytest.approx(0.0, abs=1e-12)
    assert yaw == pytest.approx(0.0, abs=1e-12)
    # east force: roll right by atan(F/W); with yaw 90 deg it is a pitch again
    roll, pitch, yaw = matrix_to_euler_zyx(attitude_from_force(np.array([0.0, 3.0, -weight]), 0.0))
    assert roll == pytest.approx(math.atan2(3.0, weight), abs=1e-12)
    roll, pitch, yaw = matrix_to_euler_zyx(
        attitude_from_force(np.array([0.0, 3.0, -weight]), math.pi / 2)
    )
    assert pitch == pytest.approx(-math.atan2(3.0, weight), abs=1e-12)
    assert yaw == pytest.approx(math.pi / 2, abs=1e-12)


def test_attitude_error_and_torque_match_the_small_angle_pd() -> None:
    gains = AttitudeGains(10.0, 0.7, 4.0, 1.0)
    inertia = np.array([0.025, 0.025, 0.02])
    rot = euler_zyx_to_matrix(0.01, 0.0, 0.0)
    e = attitude_error(rot, np.eye(3))
    assert e == pytest.approx([math.sin(0.01), 0.0, 0.0], abs=1e-12)
    omega = np.array([0.0, 0.2, 0.0])
    tau = attitude_torque(rot, omega, np.eye(3), gains, inertia)
    assert tau[0] == pytest.approx(-0.025 * 100.0 * math.sin(0.01), rel=1e-9)
    # pitch rate damped by 2 zeta wn J (gyroscopic term is zero for a single-axis rate)
    assert tau[1] == pytest.approx(-0.025 * 2 * 0.7 * 10.0 * 0.2, rel=1e-3)


def test_tilt_is_limited() -> None:
    f = limit_tilt(np.array([30.0, 0.0, -10.0]), 0.35, 1.0)
    assert math.atan2(f[0], -f[2]) == pytest.approx(0.35, abs=1e-12)
    assert f[2] == -10.0
    # never a downward thrust
    assert limit_tilt(np.array([0.0, 0.0, 5.0]), 0.35, 3.0)[2] == -3.0


def _wrench(cmd) -> Wrench:
    f, t = cmd.force_frd_n, cmd.torque_frd_nm
    return Wrench(*(float(v) for v in (*f, *t)), 0, 0)


def _fly(ctl: FlightController, body: RigidBody, ref: Reference, seconds: float):
    trace = []
    for _ in range(round(seconds / 0.01)):
        state = VehicleEstimate(
            body.pos.copy(), body.vel.copy(), body.rot.copy(), body.omega.copy()
        )
        body.step(_wrench(ctl.update(state, ref, 0.01)))
        trace.append((body.time_ns, body.pos.copy()))
    return trace


def test_altitude_step_follows_the_critically_damped_closed_form(gains, vehicle) -> None:
    # without the integral the vertical loop is z'' = -wn^2 e - 2 wn z': for a step e0,
    # e(t) = e0 (1 + wn t) exp(-wn t)
    pos = gains.position
    no_integral = PositionGains(
        pos.horizontal_wn_rad_s,
        1.0,
        pos.vertical_wn_rad_s,
        1.0,
        0.0,
        pos.integral_limit_m_s2,
        pos.integral_band_m,
        pos.max_accel_m_s2,
        pos.max_tilt_rad,
    )
    body = RigidBody(vehicle, (0.0, 0.0, -1.0))
    body.mass = vehicle.body.mass_kg  # the controller's model mass, so no steady offset
    ctl = _controller(gains, vehicle, no_integral)
    trace = _fly(ctl, body, Reference(np.array([0.0, 0.0, -1.5])), 4.0)
    wn = pos.vertical_wn_rad_s
    worst = 0.0
    for t_ns, p in trace:
        t = t_ns / 1e9
        expected_z = -1.5 + 0.5 * (1 + wn * t) * math.exp(-wn * t)
        worst = max(worst, abs(p[2] - expected_z))
    # zero-order hold at 100 Hz lags the continuous law by about half a period
    assert worst < 0.01


def test_horizontal_step_converges_and_the_integral_removes_the_payload_offset(
    gains, vehicle
) -> None:
    body = RigidBody(vehicle, (0.0, 0.0, -1.0))  # carries the end-effector the model ignores
    ctl = _controller(gains, vehicle)
    trace = _fly(ctl, body, Reference(np.array([1.0, -0.5, -1.2]), yaw_rad=0.5), 12.0)
    final = trace[-1][1]
    assert np.linalg.norm(final - [1.0, -0.5, -1.2]) < 0.005
    assert matrix_to_euler_zyx(body.rot)[2] == pytest.approx(0.5, abs=0.01)


def test_update_is_its_reference_functions_bit_for_bit(gains, vehicle) -> None:
    # update() has limit_tilt, attitude_from_force and attitude_torque written out (a
    # 100 Hz path): the same operations in the same order, so the same floats
    rng = np.random.default_rng(23)
    body = vehicle.body
    fast = FlightController(gains.position, gains.attitude, body.mass_kg, body.inertia_kg_m2, 30.0)
    slow = FlightController(gains.position, gains.attitude, body.mass_kg, body.inertia_kg_m2, 30.0)
    dt = 0.01
    for _ in range(300):
        roll, pitch, yaw = rng.uniform(-0.4, 0.4, 3)
        rot = tuple(tuple(float(x) for x in row) for row in euler_zyx_to_matrix(roll, pitch, yaw))
        state = VehicleEstimate(
            tuple(float(x) for x in rng.uniform(-1, 1, 3)),
            tuple(float(x) for x in rng.uniform(-1, 1, 3)),
            rot,
            tuple(float(x) for x in rng.uniform(-1, 1, 3)),
        )
        ref = Reference(
            tuple(float(x) for x in rng.uniform(-1, 1, 3)),
            tuple(float(x) for x in rng.uniform(-0.5, 0.5, 3)),
            tuple(float(x) for x in rng.uniform(-0.5, 0.5, 3)),
            float(rng.uniform(-3, 3)),
        )
        push = tuple(float(x) for x in rng.uniform(-3, 3, 3))
        moment = tuple(float(x) for x in rng.uniform(-0.1, 0.1, 3))
        got = fast.update(state, ref, dt, push, moment)
        # the same period from the functions
        acc = slow.desired_acceleration(state, ref, dt)
        m = slow.mass_kg
        force = (m * acc[0] + push[0], m * acc[1] + push[1], m * (acc[2] - G) + push[2])
        force = limit_tilt(force, gains.position.max_tilt_rad, 0.2 * m * G)
        rot_d = attitude_from_force(force, ref.yaw_rad)
        omega_d = fast._omega_d  # the desired rate's smoothing lives in update only
        along = force[0] * rot[0][2] + force[1] * rot[1][2] + force[2] * rot[2][2]
        thrust = min(max(-along, 0.0), 30.0)
        torque = attitude_torque(
            rot, state.omega_frd_rad_s, rot_d, gains.attitude, body.inertia_kg_m2, omega_d
        )
        torque = (torque[0] + moment[0], torque[1] + moment[1], torque[2] + moment[2])
        assert got.thrust_n == thrust
        assert got.torque_frd_nm == torque
        assert got.rot_desired_ned_frd == rot_d
