"""The vehicle against closed forms, over real loopback UDP in lockstep."""

from __future__ import annotations

import itertools
import math

import pytest
from sim_helpers import BARE, NO_GRAVITY, G, fit_quadratic, lockstep, wrench

from airobots.models.vehicle import load_vehicle

DT_S = 0.01


def test_free_fall_follows_z0_plus_half_g_t_squared() -> None:
    z0 = -3.0
    start = {"start.landed": False, "start.position_ned_m": [0.0, 0.0, z0]}
    with lockstep(vehicle=start) as (_, _, client):
        worst = 0.0
        for k in range(1, 51):  # 0.5 s
            pose, _, _ = client.step(wrench(ts=k))
            t = k * DT_S
            worst = max(worst, abs(pose.z_m - (z0 + 0.5 * G * t * t)))
            assert pose.x_m == pytest.approx(0.0, abs=1e-6)
            assert pose.y_m == pytest.approx(0.0, abs=1e-6)
    assert worst < 1e-3


def test_constant_upward_force_gives_f_over_m_minus_g() -> None:
    mass = load_vehicle().body.mass_kg
    force = 30.0
    start = {"start.landed": False, "start.position_ned_m": [0.0, 0.0, -2.0]}
    with lockstep(vehicle=start, **BARE) as (_, _, client):
        ts, zs = [], []
        for k in range(1, 31):
            pose, _, _ = client.step(wrench(fz=-force, ts=k))  # upward thrust is -FZ
            ts.append(k * DT_S)
            zs.append(-pose.z_m)  # height, up positive
    accel, _, _ = fit_quadratic(ts, zs)
    assert accel == pytest.approx(force / mass - G, rel=0.01)


def test_yaw_torque_gives_tau_over_izz() -> None:
    izz = load_vehicle().body.inertia_kg_m2[2]
    tau = 0.02
    start = {"start.landed": False, "start.position_ned_m": [0.0, 0.0, -2.0]}
    with lockstep(vehicle=start, scene=NO_GRAVITY, **BARE) as (_, _, client):
        ts, yaws = [], []
        for k in range(1, 31):
            pose, _, _ = client.step(wrench(tz=tau, ts=k))
            ts.append(k * DT_S)
            yaws.append(pose.yaw_rad)
            assert abs(pose.roll_rad) < 1e-4 and abs(pose.pitch_rad) < 1e-4
    accel, _, _ = fit_quadratic(ts, yaws)
    assert accel == pytest.approx(tau / izz, rel=0.01)


def test_torque_free_spin_about_a_principal_axis_stays_constant() -> None:
    start = {"start.landed": False, "start.position_ned_m": [0.0, 0.0, -2.0]}
    with lockstep(vehicle=start, scene=NO_GRAVITY, **BARE) as (sim, _, client):
        for k in range(1, 11):
            client.step(wrench(tx=0.05, ts=k))
        rolls = []
        for k in range(11, 61):
            pose, _, _ = client.step(wrench(ts=k))
            rolls.append(pose.roll_rad)
        rate = sim.vehicle_state().rate_frd_rad_s
    unwrapped = [rolls[0]]
    for r in rolls[1:]:
        unwrapped.append(unwrapped[-1] + math.remainder(r - unwrapped[-1], 2 * math.pi))
    rates = [(b - a) / DT_S for a, b in itertools.pairwise(unwrapped)]
    expected = 0.05 * 0.1 / load_vehicle().body.inertia_kg_m2[0]  # tau * t / Ixx
    assert min(rates) == pytest.approx(expected, rel=2e-3)
    assert max(rates) - min(rates) < 1e-4 * expected + 2e-6 / DT_S  # POSE quantum is 1e-6 rad
    assert rate[0] == pytest.approx(expected, rel=2e-3)
    assert abs(rate[1]) < 1e-9 and abs(rate[2]) < 1e-9


def test_forward_force_at_yaw_90_deg_moves_east() -> None:
    start = {
        "start.landed": False,
        "start.position_ned_m": [0.0, 0.0, -2.0],
        "start.yaw_rad": math.pi / 2,
    }
    with lockstep(vehicle=start, scene=NO_GRAVITY, **BARE) as (_, _, client):
        for k in range(1, 31):
            pose, _, _ = client.step(wrench(fx=2.0, ts=k))
    assert pose.y_m > 0.04  # F/m t^2/2 = 2/1.8 * 0.09 / 2 = 0.05 m east
    assert abs(pose.x_m) < 1e-4
    assert pose.yaw_rad == pytest.approx(math.pi / 2, abs=1e-6)


@pytest.mark.slow
def test_landed_with_zero_wrench_drifts_less_than_1_mm_in_10_s() -> None:
    with lockstep() as (_, _, client):
        first, _, _ = client.step(wrench(ts=1))
        for k in range(2, 1001):
            pose, _, _ = client.step(wrench(ts=k))
    drift = math.dist((first.x_m, first.y_m, first.z_m), (pose.x_m, pose.y_m, pose.z_m))
    assert drift < 1e-3
    # resting on its feet: the CoM at the landed height above the floor (z = 0 NED)
    assert pose.z_m == pytest.approx(-load_vehicle().body.landed_com_height_m, abs=2e-3)


def test_flying_into_the_wall_stops_at_the_wall() -> None:
    # the mockup wall's south face is at x = 3.0 m NED; start 0.5 m short of it, no gravity;
    # the tool tip touches first, its sensor spring bounces the vehicle, which then stays pinned
    start = {"start.landed": False, "start.position_ned_m": [2.5, 0.0, -1.2]}
    with lockstep(vehicle=start, scene=NO_GRAVITY) as (sim, _, client):
        xs = []
        for k in range(1, 251):
            pose, _, _ = client.step(wrench(fx=3.0, ts=k))
            xs.append(pose.x_m)
        touching = sim.client.getContactPoints(
            bodyA=sim.body_id, bodyB=sim.scene_body_ids["mockup_wall"]
        )
    hull_face_m = load_vehicle().body.hull_radius_m * math.cos(math.pi / 8)
    assert max(xs) < 3.0 - hull_face_m
    assert max(xs[-50:]) - min(xs[-50:]) < 5e-3  # pinned against the wall by the push
    assert touching
