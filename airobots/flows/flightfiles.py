"""The vehicle, scene, mission and gains a log was flown with, from its attachments.

A log carries the files of its flight as MCAP attachments. Their role is
told by their TOML content (a mission has `[[step]]`, a vehicle `[body]`,
...), since a user may name them anything; a file whose content says
nothing is placed by its name. A missing file falls back to the shipped
default with a warning, and `--vehicle FILE` overrides the attached vehicle.
How the simulator was stepped (physics sub-steps, manipulator on or off,
test stand) travels as a `sim_options.json` attachment.
"""

from __future__ import annotations

import dataclasses
import json
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from airobots.control.gains import Gains, load_gains
from airobots.control.station import StationConfig, ToolOutput, VehicleOutput
from airobots.errors import ConfigError, LogError, SimError
from airobots.log.attachments import Attachment, by_role
from airobots.log.reader import FlightLog
from airobots.models.mission import Mission, load_mission
from airobots.models.scene import Scene, load_scene
from airobots.models.vehicle import VehicleParams, load_vehicle
from airobots.recorder.flight_recorder import FlightRecorder
from airobots.recorder.offload import RecorderProcess
from airobots.sim.simulator import SimOptions

# metadata keys (in the log's "airobots" metadata record) that say how the
# ground station was configured; only a JOYSTICK re-fly needs them
META_VEHICLE_OUTPUT = "station_vehicle_output"
META_TOOL_OUTPUT = "station_tool_output"


@dataclass(frozen=True)
class FlightFiles:
    """Everything needed to fly a log again; `sources` names where each came from."""

    vehicle: VehicleParams
    scene: Scene
    mission: Mission | None
    gains: Gains | None  # None when the ground station's files were not asked for
    station: StationConfig
    sources: Mapping[str, str]
    warnings: tuple[str, ...]
    sim_options: SimOptions = dataclasses.field(default_factory=SimOptions)


# how the simulator was stepped (physics rate, manipulator, test stand): the
# same vehicle stepped otherwise is another flight
SIM_OPTIONS_ATTACHMENT = "sim_options.json"
_SIM_OPTION_KEYS = ("period_ns", "tick_ns", "physics_substeps", "fixed_base", "manipulator")


def sim_options_json(options: SimOptions) -> bytes:
    """The `sim_options.json` attachment of a flight stepped with `options`."""
    fields = {f.name: getattr(options, f.name) for f in dataclasses.fields(options)}
    return json.dumps({k: fields[k] for k in _SIM_OPTION_KEYS if k in fields}).encode()


def attach_sim_options(recorder: FlightRecorder | RecorderProcess, options: SimOptions) -> None:
    """Store the simulator's options in the log, so `airobots check` steps it the same way."""
    recorder.attach(SIM_OPTIONS_ATTACHMENT, "application/json", sim_options_json(options))


def _sim_options(log: FlightLog) -> SimOptions | None:
    att = log.attachments.get(SIM_OPTIONS_ATTACHMENT)
    if att is None:
        return None
    try:
        data = json.loads(att.data)
        known = {f.name for f in dataclasses.fields(SimOptions)}
        return SimOptions(**{k: v for k, v in data.items() if k in known and k != "gui"})
    except (ValueError, TypeError, RecursionError, SimError) as err:
        raise LogError(f"{log.path.name}: bad {SIM_OPTIONS_ATTACHMENT} attachment: {err}") from err


def attachments_by_role(log: FlightLog) -> dict[str, Attachment]:
    """The first attachment of each role (the one rule of `airobots.log.attachments`)."""
    return by_role(log.attachments)


def _station_config(meta: Mapping[str, str], mission: Mission | None) -> StationConfig:
    try:
        vehicle_output = VehicleOutput(meta.get(META_VEHICLE_OUTPUT, "wrench"))
        tool_output = ToolOutput(meta.get(META_TOOL_OUTPUT, "eeforce"))
    except ValueError as err:
        raise LogError(f"bad ground-station setting in the log's metadata: {err}") from err
    return StationConfig.for_mission(mission, vehicle_output, tool_output)


def flight_files(
    log: FlightLog, vehicle_override: Path | str | None = None, station: bool = True
) -> FlightFiles:
    """Load the files attached to `log` (defaults where absent; `vehicle_override` wins).

    `station` False skips the ground station's files (mission, gains): a re-fly
    of recorded commands needs none, so an old gains file cannot stop it.
    Raises ConfigError when a file that is needed is invalid.
    """
    found = attachments_by_role(log)
    warnings: list[str] = []
    sources: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="airobots-log-files-") as tmp:
        paths: dict[str, Path] = {}
        for role, att in found.items():
            p = Path(tmp) / role / Path(att.name).name
            p.parent.mkdir()
            p.write_bytes(att.data)
            paths[role] = p
            sources[role] = f"attachment {att.name}"
        if vehicle_override is not None:
            paths["vehicle"] = Path(vehicle_override)
            sources["vehicle"] = str(vehicle_override)
            if not Path(vehicle_override).is_file():
                raise ConfigError(f"vehicle file not found: {vehicle_override}")
        for role in ("vehicle", "scene"):
            if role not in paths:
                warnings.append(f"{log.path.name} carries no {role} file: using the default")
                sources[role] = "default"
        if "gains" not in paths:
            sources["gains"] = "default"
        mission: Mission | None = None
        gains: Gains | None = None
        try:
            vehicle = load_vehicle(paths.get("vehicle"))
            scene = load_scene(paths.get("scene"))
            if station:
                mission = load_mission(paths["mission"]) if "mission" in paths else None
                gains = load_gains(paths.get("gains"))
        except ConfigError as err:
            # name the attachment, not its temporary copy
            message = str(err)
            for role, att in found.items():
                if role == "vehicle" and vehicle_override is not None:
                    continue  # the user's --vehicle file is named as given
                message = message.replace(str(paths.get(role, "")), f"the attached {att.name}")
            raise ConfigError(message) from err
    meta = log.metadata.get("airobots", {})
    options = _sim_options(log)
    if options is None:
        warnings.append(
            f"{log.path.name} carries no {SIM_OPTIONS_ATTACHMENT}: stepping with the "
            f"simulator's defaults"
        )
        options = SimOptions()
        sources["sim_options"] = "default"
    else:
        sources["sim_options"] = f"attachment {SIM_OPTIONS_ATTACHMENT}"
    return FlightFiles(
        vehicle,
        scene,
        mission,
        gains,
        _station_config(meta, mission),
        sources,
        tuple(warnings),
        options,
    )
