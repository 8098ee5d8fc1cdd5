"""The pieces that let physics run at 500 Hz: pose sensor, attitude fast path, soft stops."""

from __future__ import annotations

import math

import numpy as np
import pytest
from click.testing import CliRunner
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_helpers import NO_GRAVITY, G, make_sim

from airobots.errors import SimError
from airobots.models import frames
from airobots.models.vehicle import load_vehicle
from airobots.sim import SimOptions
from airobots.sim.body import STOP_STIFFNESS_N_M, EeGeometry
from airobots.sim.sensors import PoseSensor, attitude_ned_and_matrix
from airobots_cli.main import cli

unit = st.floats(-1.0, 1.0, allow_nan=False)


@given(unit, unit, unit, unit)
def test_scalar_attitude_matches_the_frames_module(x: float, y: float, z: float, w: float) -> None:
    q = (x, y, z, w)
    if math.sqrt(x * x + y * y + z * z + w * w) < 1e-3:
        return
    roll, pitch, yaw, m = attitude_ned_and_matrix(q)
    expected = frames.attitude_ned_from_nwu_quat(q)
    # angle by angle, modulo 2 pi (roll and yaw are +-pi at the seam)
    for got, want in zip((roll, pitch, yaw), expected, strict=True):
        assert math.remainder(got - want, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
    assert float(np.max(np.abs(np.reshape(m, (3, 3)) - frames.quat_xyzw_to_matrix(q)))) < 1e-12


def test_attitude_at_gimbal_lock_puts_the_rotation_in_yaw() -> None:
    q = frames.nwu_quat_from_attitude_ned(0.0, math.pi / 2, 0.3)
    roll, pitch, yaw, _ = attitude_ned_and_matrix(q)
    assert pitch == pytest.approx(math.pi / 2)
    assert roll == 0.0
    assert yaw == pytest.approx(frames.attitude_ned_from_nwu_quat(q)[2], abs=1e-9)


@settings(max_examples=50)
@given(st.tuples(unit, unit, unit), st.tuples(unit, unit, unit), st.floats(1e-4, 5e-3))
def test_pose_sensor_reading_inverts_to_internal(
    velocity: tuple[float, float, float], rate: tuple[float, float, float], step_s: float
) -> None:
    sensor = PoseSensor(step_s)
    quat = frames.nwu_quat_from_attitude_ned(0.1, -0.2, 0.3)
    pos, q = sensor.read(*sensor.to_internal((1.0, 2.0, 3.0), quat, velocity, rate), velocity, rate)
    assert pos == pytest.approx((1.0, 2.0, 3.0), abs=1e-12)
    assert abs(float(np.dot(q, quat))) == pytest.approx(1.0, abs=1e-12)


def test_symplectic_positions_lead_and_the_sensor_reads_the_closed_form() -> None:
    """Constant acceleration a from x0, v0: Bullet's x_n is off by (a t - v0) h / 2, the sensor
    reads x0 + v0 t + a t^2 / 2 once the start state went through `to_internal`."""
    h, a, x0, v0 = 0.002, -G, 3.0, 0.7
    sensor = PoseSensor(h)
    (x, _, _), _ = sensor.to_internal((x0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (v0, 0, 0), (0, 0, 0))
    v = v0
    for n in range(1, 251):
        v += a * h
        x += v * h
        t = n * h
        (read, _, _), _ = sensor.read((x, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (v, 0, 0), (0, 0, 0))
        assert read == pytest.approx(x0 + v0 * t + 0.5 * a * t * t, abs=1e-12)


def test_set_state_reads_back_as_given_while_moving() -> None:
    with make_sim(scene=NO_GRAVITY, manipulator=False) as sim:
        sim.set_state((1.0, -2.0, -3.0), 0.1, -0.05, 0.4, (0.5, -0.3, 0.2), (0.3, -0.2, 0.6))
        s = sim.vehicle_state()
    assert s.position_ned_m == pytest.approx((1.0, -2.0, -3.0), abs=1e-12)
    assert (s.roll_rad, s.pitch_rad, s.yaw_rad) == pytest.approx((0.1, -0.05, 0.4), abs=1e-12)
    assert s.velocity_ned_m_s == pytest.approx((0.5, -0.3, 0.2), abs=1e-12)
    assert s.rate_frd_rad_s == pytest.approx((0.3, -0.2, 0.6), abs=1e-9)


def test_idle_end_effector_rests_on_its_soft_z_stop_by_its_weight_over_the_stiffness() -> None:
    """On the stand, gravity pulls the end-effector down (+z FRD) onto its stop: it settles
    m g / k past the stop (the carriages and the discs below it: ee_mass_kg in all)."""
    params = load_vehicle()
    upper_z = EeGeometry.from_params(params).upper_base_m[2]
    with make_sim(fixed_base=True) as sim:
        for _ in range(100):
            tel = sim.step()
    past = tel.ee.position_base_m[2] - upper_z
    assert past == pytest.approx(params.manipulator.ee_mass_kg * G / STOP_STIFFNESS_N_M, rel=0.02)
    assert abs(tel.ee.velocity_base_m_s[2]) < 1e-6


def test_a_lateral_push_settles_f_over_k_past_the_y_stop() -> None:
    force = 1.5
    geom = EeGeometry.from_params(load_vehicle())
    with make_sim(fixed_base=True, scene=NO_GRAVITY) as sim:
        sim.command_ee_force((0.0, force, 0.0))
        for _ in range(100):
            tel = sim.step()
    past = tel.ee.position_base_m[1] - geom.upper_base_m[1]
    assert past == pytest.approx(force / STOP_STIFFNESS_N_M, rel=0.02)


def test_physics_rate_must_be_a_multiple_of_the_tick_rate() -> None:
    assert SimOptions.substeps_for_hz(500) == 1
    assert SimOptions.substeps_for_hz(2000) == 4
    assert SimOptions(physics_substeps=4).physics_hz == 2000
    with pytest.raises(SimError, match="multiple of 500 Hz, got 750"):
        SimOptions.substeps_for_hz(750)


def test_physics_rate_is_at_most_100_khz() -> None:
    assert SimOptions.substeps_for_hz(100_000) == 200
    assert SimOptions(physics_substeps=200).physics_hz == 100_000
    limit = r"at most 100000 Hz \(physics_substeps <= 200 at the 2 ms tick\)"
    with pytest.raises(SimError, match=limit + r", got 500000000 Hz \(1000000 substeps\)"):
        SimOptions.substeps_for_hz(500_000_000)
    with pytest.raises(SimError, match=limit + r", got 100500 Hz \(201 substeps\)"):
        SimOptions(physics_substeps=201)
    # the bound is a rate: a longer tick allows more substeps
    assert SimOptions(tick_ns=5_000_000, physics_substeps=500).physics_hz == 100_000
    with pytest.raises(SimError, match=r"physics_substeps <= 500 at the 5 ms tick"):
        SimOptions(tick_ns=5_000_000, physics_substeps=501)


def test_sim_cli_rejects_a_physics_rate_past_the_bound() -> None:
    result = CliRunner().invoke(cli, ["sim", "--lockstep", "--physics-hz", "500000000"])
    assert result.exit_code != 0
    assert result.output.strip().splitlines() == [
        "error: the physics rate must be at most 100000 Hz (physics_substeps <= 200 at the "
        "2 ms tick), got 500000000 Hz (1000000 substeps)"
    ]
