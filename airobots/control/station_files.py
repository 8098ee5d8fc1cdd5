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
    config = StationConfig.for_mission(mission, VehicleOutput(output), ToolOutput(tool_output))
    return StationCore(vehicle, gains, mission, config), mission
