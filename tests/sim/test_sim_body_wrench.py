"""The vehicle wrench acts in body axes at every physics step, not once per tick.

Closed form: a level vehicle spinning about its vertical principal axis at a
constant rate w, under a constant body-axis force F along body x (and its
weight held by body z), has the world-frame acceleration F/m (cos wt, sin wt)
(NED, yaw = wt), hence the velocity F/(m w) (sin wt, 1 - cos wt). Applied
once per 2 ms tick (the direction held at the tick's start attitude for both
1 ms steps), the force trails the attitude by a step on every other step and
the velocity's direction is off by ~w h / 2 (3 mrad at 6 rad/s), 30 times
this test's tolerance.
"""

from __future__ import annotations

import math

import pytest

from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.sim.simulator import SimOptions, Simulator

RATE_RAD_S = 6.0
FORCE_N = 2.0
DURATION_S = 0.5


@pytest.mark.parametrize("substeps", [2, 4])
def test_body_force_follows_a_spinning_vehicle(substeps: int) -> None:
    vehicle = load_vehicle()
    scene = load_scene()
    options = SimOptions(manipulator=False, physics_substeps=substeps)
    with Simulator(vehicle, scene, options) as sim:
        mass = vehicle.body.mass_kg
        sim.set_state((0.0, 0.0, -5.0), 0.0, 0.0, 0.0, rate_frd_rad_s=(0.0, 0.0, RATE_RAD_S))
        sim.command_wrench((FORCE_N, 0.0, -mass * scene.gravity_m_s2), (0.0, 0.0, 0.0))
        periods = round(DURATION_S * 1e9 / options.period_ns)
        for _ in range(periods):
            sim.advance()
        state = sim.vehicle_state()
    t = periods * options.period_ns * 1e-9
    wt = RATE_RAD_S * t
    scale = FORCE_N / (mass * RATE_RAD_S)
    expected = (scale * math.sin(wt), scale * (1.0 - math.cos(wt)))
    assert state.yaw_rad == pytest.approx(math.remainder(wt, 2 * math.pi), abs=1e-9)
    # 1e-4 of the speed F t / m that a non-spinning vehicle would reach: the old
    # per-tick wrench is off by 3e-3 of it
    tol = 1e-4 * FORCE_N * t / mass
    vx, vy, vz = state.velocity_ned_m_s
    assert vx == pytest.approx(expected[0], abs=tol)
    assert vy == pytest.approx(expected[1], abs=tol)
    assert vz == pytest.approx(0.0, abs=tol)
