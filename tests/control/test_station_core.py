"""StationCore period by period, against our own rigid body (no simulator)."""

from __future__ import annotations

import numpy as np
import pytest
from rigid_body_model import RigidBody

from airobots.codecs.packets import CInputs, EEForce, MInputs, Omega, Wrench
from airobots.control.gains import load_gains
from airobots.control.modes import FlightMode
from airobots.control.pilot import MissionPilot
from airobots.control.station import (
    PilotInput,
    ReceivedTelemetry,
    StationConfig,
    StationCore,
    ToolOutput,
    VehicleOutput,
)
from airobots.models import delta
from airobots.models.mission import mission_from_dict
from airobots.models.vehicle import load_vehicle

VEHICLE = load_vehicle()
GAINS = load_gains()


def _core(output: str = "wrench", tool: str = "eeforce", mission=None) -> StationCore:
    extra = {"takeoff_altitude_m": mission.takeoff_altitude_m} if mission else {}
    config = StationConfig(
        vehicle_output=VehicleOutput(output), tool_output=ToolOutput(tool), **extra
    )
    return StationCore(VEHICLE, GAINS, mission, config)


def _landed() -> RigidBody:
    start = VEHICLE.start_position_ned_m
    return RigidBody(VEHICLE, start, floor_z_ned_m=start[2])


def test_engine_off_sends_nothing_that_flies() -> None:
    body = _landed()
    w = _core().step(body.telemetry(), PilotInput(0)).vehicle_packet
    assert isinstance(w, Wrench) and (w.fx_n, w.fy_n, w.fz_n, w.tau_x_nm) == (0, 0, 0, 0)
    c = _core("cinputs").step(body.telemetry(), PilotInput(0)).vehicle_packet
    assert isinstance(c, CInputs) and c.servos == (2048,) * 8 + (0,)


def test_buttons_are_forwarded_in_the_wrench_for_the_simulator() -> None:
    step = _core().step(_landed().telemetry(), PilotInput(66))  # drop waypoint
    assert isinstance(step.vehicle_packet, Wrench) and step.vehicle_packet.buttons == 66


def test_imu_reset_takes_the_still_gyro_reading_as_its_bias() -> None:
    core = _core()
    body = _landed()
    tel = body.telemetry()
    biased = ReceivedTelemetry(tel.pose, Omega(520, 500, 512, tel.omega.timestamp), tel.mstate)
    core.step(biased, PilotInput(8))
    core.step(biased, PilotInput(256))
    fs = VEHICLE.gyro.omega_fs_rad_s
    assert core.gyro_bias_rad_s == pytest.approx([8 * fs / 512, -12 * fs / 512, 0.0])
    assert core.step(biased, PilotInput(0)).state.omega_frd_rad_s == pytest.approx([0, 0, 0])


@pytest.mark.parametrize("output", ["wrench", "cinputs"])
def test_take_off_hover_and_land_on_the_rigid_body(output: str) -> None:
    # a mission without steps: the pilot takes off, automatic mode has nothing to do, it lands
    mission = mission_from_dict({"takeoff_altitude_m": 0.8, "step": []})
    core = _core(output, mission=mission)
    body = _landed()
    pilot = MissionPilot()
    last = None
    modes, heights = [], []
    for _ in range(3000):
        last = core.step(body.telemetry(), pilot.update(last))
        body.step(last.vehicle_packet)
        heights.append(body.pos[2])
        if not modes or modes[-1] is not last.mode:
            modes.append(last.mode)
        if pilot.done:
            break
    assert pilot.done
    m = FlightMode
    assert modes == [m.IDLE, m.TAKE_OFF, m.FREE_FLIGHT, m.AUTO, m.LANDING, m.IDLE, m.ENGINE_OFF]
    ground = VEHICLE.start_position_ned_m[2]
    # the take-off ends within its tolerance of 0.8 m up, with little overshoot
    assert min(heights) == pytest.approx(ground - 0.8, abs=GAINS.ground.takeoff_tolerance_m)
    assert body.pos[2] == pytest.approx(ground, abs=0.005)


def test_global_reset_cuts_the_engine_in_flight() -> None:
    core = _core()
    body = RigidBody(VEHICLE, (0.0, 0.0, -1.0))
    for b in (8, 0, 160, 160, 0):
        core.step(body.telemetry(), PilotInput(b))
    step = core.step(body.telemetry(), PilotInput(32))
    assert step.mode is FlightMode.ENGINE_OFF
    assert isinstance(step.vehicle_packet, Wrench) and step.vehicle_packet.fz_n == 0.0


def test_minputs_are_the_tool_force_through_the_jacobian_transpose() -> None:
    core = _core(tool="minputs")
    step = core.step(_landed().telemetry(), PilotInput(0))
    packet = step.tool_packet
    assert isinstance(packet, MInputs)
    geom = delta.DeltaGeometry.from_params(VEHICLE.manipulator)
    q = delta.inverse_kinematics(VEHICLE.manipulator.home_base_m, geom)
    tau = np.array([packet.tau1_nm, packet.tau2_nm, packet.tau3_nm])
    # equation (4) back: the torques make the end-effector push with the commanded force
    force = delta.force_from_torques(q, tau, geom)
    assert force == pytest.approx(step.tool.force_base_n, abs=2e-3)  # 1e-4 N m quantisation
    ee = _core().step(_landed().telemetry(), PilotInput(0)).tool_packet
    assert isinstance(ee, EEForce)
    assert ee.fz_n == pytest.approx(-VEHICLE.manipulator.ee_mass_kg * 9.81, abs=1e-6)  # its weight
