"""The end-effector over loopback UDP: force sensing against a wall, free motion, momentum."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_helpers import NO_GRAVITY, fit_quadratic, lockstep, wrench

from airobots.codecs import EEForce, MInputs
from airobots.models import delta
from airobots.models.vehicle import load_vehicle

DT_S = 0.01
TIP_REACH_M = 0.362  # CoM to the tool tip's front at home: mount 0.20 + home 0.12 + sensor 0.042
STAND_WALL = {
    "box": [
        {
            "name": "stand_wall",
            "size_m": [0.1, 1.0, 1.0],
            "center_ned_m": [TIP_REACH_M + 0.02 + 0.05, 0.0, -0.5],  # face 2 cm ahead of the tip
        }
    ]
}


def test_pushing_the_wall_with_2_n_on_the_stand_measures_2_n() -> None:
    with lockstep(scene=STAND_WALL, fixed_base=True) as (sim, _, client):
        client.send_manipulator(EEForce(2.0, 0.0, 0.0, 0.0, 0))
        for k in range(1, 151):
            _, _, mstate = client.step(wrench(ts=k))
        contact_n = sim.contact_normal_force_n()
        touching = sim.client.getContactPoints(
            bodyA=sim.body_id, bodyB=sim.scene_body_ids["stand_wall"]
        )
    assert mstate is not None
    assert mstate.fx_n == pytest.approx(2.0, rel=0.02)
    assert contact_n == pytest.approx(2.0, rel=0.02)
    assert contact_n == pytest.approx(mstate.fx_n, rel=0.02)
    assert touching and all(p[3] == sim_links_sensor() for p in touching)


def sim_links_sensor() -> int:
    from airobots.sim import LINKS

    return LINKS.sensor


def test_free_end_effector_accelerates_at_f_over_m() -> None:
    m_ee = load_vehicle().manipulator.ee_mass_kg
    force = 0.2
    with lockstep(fixed_base=True) as (_, _, client):
        client.send_manipulator(EEForce(force, 0.0, 0.0, 0.0, 0))
        ts, xs = [], []
        for k in range(1, 16):  # 0.15 s: 4.5 cm, inside the 8 cm of travel
            _, _, mstate = client.step(wrench(ts=k))
            assert mstate is not None
            ts.append(k * DT_S)
            xs.append(mstate.px_m)
    accel, _, _ = fit_quadratic(ts, xs)
    assert accel == pytest.approx(force / m_ee, rel=0.01)
    assert xs[-1] < load_vehicle().manipulator.workspace_x_max_m


def test_internal_manipulator_force_conserves_momentum() -> None:
    start = {"start.landed": False, "start.position_ned_m": [0.0, 0.0, -2.0]}
    with lockstep(vehicle=start, scene=NO_GRAVITY) as (sim, _, client):
        p0 = np.array(sim.total_linear_momentum_nwu())
        client.send_manipulator(EEForce(0.1, 0.05, -0.05, 0.01, 0))
        for k in range(1, 11):
            client.step(wrench(ts=k))
        p1 = np.array(sim.total_linear_momentum_nwu())
        vehicle_v = sim.vehicle_state().velocity_ned_m_s
        ee_v = sim.ee_state().velocity_base_m_s
    assert np.linalg.norm(p1 - p0) < 1e-6
    assert ee_v[0] > 0.01  # the end-effector moved forward ...
    assert vehicle_v[0] < -1e-4  # ... and pushed the vehicle back


def test_minputs_joint_torques_move_like_the_equivalent_eeforce() -> None:
    params = load_vehicle()
    geom = delta.DeltaGeometry.from_params(params.manipulator)
    force = np.array([0.2, 0.05, -0.05])
    tau = delta.torques_from_force(delta.home_joint_angles(geom), force, geom)
    runs = []
    for packet in (
        EEForce(*force.tolist(), 0.0, 0),
        MInputs(float(tau[0]), float(tau[1]), float(tau[2]), 0.0, 0),
    ):
        with lockstep(fixed_base=True, scene=NO_GRAVITY) as (_, _, client):
            client.send_manipulator(packet)
            path = []
            for k in range(1, 13):
                _, _, mstate = client.step(wrench(ts=k))
                assert mstate is not None
                path.append((mstate.px_m, mstate.py_m, mstate.pz_m))
            runs.append(np.array(path))
    home = np.array(params.manipulator.home_base_m)
    moved = runs[0][-1] - home
    assert np.linalg.norm(moved) > 0.005
    # MINPUTS carries 1e-4 N m steps: the two motions agree to a fraction of a percent
    assert np.max(np.abs(runs[1] - runs[0])) < 0.01 * np.linalg.norm(moved)
    assert math.isclose(float(moved[1] / moved[0]), 0.25, rel_tol=0.02)
