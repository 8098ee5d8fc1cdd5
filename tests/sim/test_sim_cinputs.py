"""CINPUTS through the aerodynamic model, against hand calculations of the seed's (2)-(3)."""

from __future__ import annotations

import math

import pytest
from sim_helpers import BARE, NO_GRAVITY, fit_quadratic, lockstep

from airobots.codecs import CInputs
from airobots.models.vehicle import load_vehicle

DT_S = 0.01
AIRBORNE = {"start.landed": False, "start.position_ned_m": [0.0, 0.0, -2.0]}


def _cinputs(vanes: list[int], fan: int, ts: int) -> CInputs:
    return CInputs.from_servos([*vanes, fan], ts)


def test_neutral_vanes_give_pure_thrust_along_minus_z() -> None:
    p = load_vehicle()
    fan = 2048
    thrust = fan / 4096 * p.aero.thrust_max_n  # T = s / 4096 * T_max (PROTOCOL.md)
    with lockstep(vehicle=AIRBORNE, scene=NO_GRAVITY, **BARE) as (sim, _, client):
        ts, zs = [], []
        for k in range(1, 21):
            pose, _, _ = client.step(_cinputs([2048] * 8, fan, k))
            ts.append(k * DT_S)
            zs.append(pose.z_m)
            assert abs(pose.x_m) < 1e-6 and abs(pose.y_m) < 1e-6
            assert (
                abs(pose.roll_rad) < 1e-6
                and abs(pose.pitch_rad) < 1e-6
                and abs(pose.yaw_rad) < 1e-6
            )
        held = sim.vehicle_command
    assert held.force_frd_n == pytest.approx((0.0, 0.0, -thrust), abs=1e-12)
    assert held.torque_frd_nm == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
    accel, _, _ = fit_quadratic(ts, zs)
    assert accel == pytest.approx(-thrust / p.body.mass_kg, rel=1e-3)


def test_opposite_vanes_give_a_pure_yaw_torque() -> None:
    p = load_vehicle()
    fan, count = 3000, 2048 + 1024  # vanes 1 and 5 at +alpha_max / 2
    thrust = fan / 4096 * p.aero.thrust_max_n
    alpha = (count - 2048) / 2048 * p.servo.alpha_max_rad
    # hand calculation of (2)-(3): vane i at psi_i, r_i = (R cos psi, R sin psi, h), lift
    # k_L T alpha along t_i = (-sin psi, cos psi, 0), drag k_D T alpha^2 along +z
    r_v, h = p.aero.vane_radius_m, p.aero.vane_z_frd_m
    k_l, k_d = p.aero.vane_lift_slope_per_rad, p.aero.vane_drag_coeff_per_rad2
    force = [0.0, 0.0, -thrust]
    torque = [0.0, 0.0, 0.0]
    for psi in (0.0, math.pi):
        r = (r_v * math.cos(psi), r_v * math.sin(psi), h)
        f = (
            -k_l * thrust * alpha * math.sin(psi),
            k_l * thrust * alpha * math.cos(psi),
            k_d * thrust * alpha**2,
        )
        for i in range(3):
            force[i] += f[i]
        torque[0] += r[1] * f[2] - r[2] * f[1]
        torque[1] += r[2] * f[0] - r[0] * f[2]
        torque[2] += r[0] * f[1] - r[1] * f[0]
    assert torque[2] == pytest.approx(2 * r_v * k_l * thrust * alpha)
    vanes = [count, 2048, 2048, 2048, count, 2048, 2048, 2048]
    with lockstep(vehicle=AIRBORNE, scene=NO_GRAVITY, **BARE) as (sim, _, client):
        ts, yaws, zs = [], [], []
        for k in range(1, 21):
            pose, _, _ = client.step(_cinputs(vanes, fan, k))
            ts.append(k * DT_S)
            yaws.append(pose.yaw_rad)
            zs.append(pose.z_m)
            assert abs(pose.x_m) < 1e-6 and abs(pose.y_m) < 1e-6
        held = sim.vehicle_command
    assert held.force_frd_n == pytest.approx(tuple(force), abs=1e-12)
    assert held.torque_frd_nm == pytest.approx(tuple(torque), abs=1e-12)
    assert held.torque_frd_nm[0] == pytest.approx(0.0, abs=1e-12)
    assert held.torque_frd_nm[1] == pytest.approx(0.0, abs=1e-12)
    yaw_accel, _, _ = fit_quadratic(ts, yaws)
    assert yaw_accel == pytest.approx(torque[2] / p.body.inertia_kg_m2[2], rel=0.01)
    z_accel, _, _ = fit_quadratic(ts, zs)
    assert z_accel == pytest.approx(force[2] / p.body.mass_kg, rel=1e-3)
