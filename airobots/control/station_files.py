"""Building a ground-station core from its files: vehicle, gains, mission."""

from __future__ import annotations

from airobots.control.gains import load_gains
from airobots.control.station import StationConfig, StationCore, ToolOutput, VehicleOutput
from airobots.models.mission import (
    DEFAULT_MISSION_PATH,
    Mission,
    check_mission_limits,
    load_mission,
)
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
    if mission is not None:  # before anything flies: a contact it cannot press never ends
        check_mission_limits(
            mission,
            str(mission_file or DEFAULT_MISSION_PATH),
            vehicle_force_max_n=vehicle.lateral_force_max_n,
            tool_force_max_n=gains.manipulator.max_force_n,
        )
    config = StationConfig.for_mission(mission, VehicleOutput(output), ToolOutput(tool_output))
    return StationCore(vehicle, gains, mission, config), mission
