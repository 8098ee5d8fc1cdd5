"""The real simulator and the ground station over real UDP on 127.0.0.1, in lockstep."""

from __future__ import annotations

import socket
from collections.abc import Callable
from dataclasses import dataclass

from airobots.codecs import DEFAULT_PORTS, Joystick
from airobots.control.flight_log import FlightTrace
from airobots.control.gains import load_gains
from airobots.control.pilot import MissionPilot
from airobots.control.station import (
    ReceivedTelemetry,
    StationConfig,
    StationCore,
    StationStep,
    ToolOutput,
    VehicleOutput,
)
from airobots.control.udp import GroundStation, GroundStationOptions
from airobots.models.mission import Mission, load_mission
from airobots.models.scene import load_scene
from airobots.models.vehicle import load_vehicle
from airobots.net import free_port_offset
from airobots.sim.server import ServerOptions, SimServer
from airobots.sim.simulator import Simulator

Hook = Callable[[StationStep, ReceivedTelemetry, "Flight"], None]


@dataclass
class Flight:
    """What a test flight leaves behind."""

    core: StationCore
    trace: FlightTrace
    gs: GroundStation
    mission: Mission | None
    joystick_sock: socket.socket | None = None

    def send_joystick(self, joy: Joystick) -> None:
        """One JOYSTICK datagram to the ground station's joystick port, over UDP."""
        assert self.joystick_sock is not None
        self.joystick_sock.sendto(joy.pack(), ("127.0.0.1", self.gs.options.ports.joystick))


def fly(
    *,
    output: str = "wrench",
    tool_output: str = "eeforce",
    mission: Mission | None = None,
    autopilot: bool = False,
    duration_s: float = 60.0,
    hook: Hook | None = None,
) -> Flight:
    """Fly in lockstep until the mission pilot is done or `duration_s` of telemetry."""
    vehicle = load_vehicle()
    gains = load_gains()
    if autopilot and mission is None:
        mission = load_mission()
    config = StationConfig(
        vehicle_output=VehicleOutput(output),
        tool_output=ToolOutput(tool_output),
        **(
            {
                "takeoff_altitude_m": mission.takeoff_altitude_m,
                "climb_speed_mps": mission.climb_speed_mps,
                "descent_speed_mps": mission.descent_speed_mps,
            }
            if mission
            else {}
        ),
    )
    core = StationCore(vehicle, gains, mission, config)
    ports = DEFAULT_PORTS.with_offset(free_port_offset())
    sim = Simulator(vehicle, load_scene())
    server = SimServer(sim, ServerOptions(ports=ports, lockstep=True))
    trace = FlightTrace()
    flight_box: list[Flight] = []

    def on_step(step: StationStep, telemetry: ReceivedTelemetry) -> None:
        trace(step, telemetry)
        if hook is not None:
            hook(step, telemetry, flight_box[0])

    gs = GroundStation(
        core,
        GroundStationOptions(ports=ports, duration_ns=int(duration_s * 1e9)),
        pilot=MissionPilot(land=mission.land) if autopilot and mission else None,
        on_step=on_step,
    )
    flight = Flight(core, trace, gs, mission, socket.socket(socket.AF_INET, socket.SOCK_DGRAM))
    flight_box.append(flight)
    thread = server.start()
    try:
        gs.kick()
        gs.run(lockstep=True)
    finally:
        server.stop()
        thread.join(5.0)
        server.close()
        gs.close()
        sim.close()
        assert flight.joystick_sock is not None
        flight.joystick_sock.close()
    return flight
