"""Building a ground-station core from its files: vehicle, gains, mission."""

from __future__ import annotations

from airobots.control.gains import load_gains
from airobots.control.station import StationConfig, StationCore, ToolOutput, VehicleOutput
from airobots.models.mission import Mission, load_mission
from airobots.models.vehicle import load_vehicle


def make_station(
    vehicle_file: str | None,
    gains_file: str | None,
    mission_file: str | None,
    output: str,
    tool_output: str,
    mission_default: bool,
) -> tuple[StationCore, Mission | None]:
    """The ground-station core from files (None: the shipped defaults) and output choices."""
    vehicle = load_vehicle(vehicle_file)
    gains = load_gains(gains_file)
    mission = load_mission(mission_file) if (mission_file or mission_default) else None
    base = StationConfig()
    config = StationConfig(
        vehicle_output=VehicleOutput(output),
        tool_output=ToolOutput(tool_output),
        takeoff_altitude_m=mission.takeoff_altitude_m if mission else base.takeoff_altitude_m,
        climb_speed_mps=mission.climb_speed_mps if mission else base.climb_speed_mps,
        descent_speed_mps=mission.descent_speed_mps if mission else base.descent_speed_mps,
    )
    return StationCore(vehicle, gains, mission, config), mission
