"""`airobots sim --record FILE`: a FlightRecorder on the simulator's packet tap."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from airobots.clock import wall_time_ns
from airobots.codecs import frame_limit_bytes
from airobots.recorder.flight_recorder import INFO, FlightRecorder, RecorderConfig, default_metadata


def sim_recorder(
    path: str | os.PathLike[str],
    vehicle: Any,
    vehicle_toml: str,
    scene_file: Path | None = None,
    mission_file: Path | None = None,
    config: RecorderConfig | None = None,
    force: bool = False,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
) -> FlightRecorder:
    """A recorder for a simulated flight: the effective vehicle file attached as
    vehicle.toml, the scene (and mission) files as given or the packaged defaults,
    the end-effector frame placed at the manipulator mount."""
    from importlib import resources

    mount = tuple(float(v) for v in vehicle.manipulator.mount_frd_m)
    base = config or RecorderConfig()
    cams = vehicle.cameras
    limit = frame_limit_bytes([(c.width_px, c.height_px) for c in (cams.stereo, cams.operator)])
    cfg = RecorderConfig(
        **{
            **base.__dict__,
            "manipulator_offset_flu_m": (mount[0], -mount[1], -mount[2]),
            "max_frame_bytes": limit,
        }
    )
    attachments: list[Any] = [("vehicle.toml", vehicle_toml.encode())]
    if scene_file is None:
        scene = resources.files("airobots") / "data" / "scene" / "arena.toml"
        attachments.append(("scene.toml", scene.read_bytes()))
    else:
        attachments.append(scene_file)
    if mission_file is not None:
        attachments.append(mission_file)
    return FlightRecorder(
        path,
        cfg,
        metadata=default_metadata("sim"),
        attachments=attachments,
        force=force,
        inputs=[p for p in inputs if p is not None],
    )


def sim_log(recorder: FlightRecorder, echo: Callable[[str], None]) -> Callable[[str], None]:
    """The simulator's log callback, also writing each line to /events."""

    def log(line: str) -> None:
        echo(line)
        recorder.log_event(wall_time_ns(), INFO, "sim", line)

    return log
