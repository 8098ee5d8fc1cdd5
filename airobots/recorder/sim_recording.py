"""`airobots sim --record FILE`: a FlightRecorder on the simulator's packet tap."""

from __future__ import annotations

import io
import os
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import IO, Any, cast

from airobots.clock import wall_time_ns
from airobots.codecs import frame_limit_bytes
from airobots.log.live import LiveHub
from airobots.log.mcap_out import ChunkPolicy, McapSink
from airobots.recorder.events import INFO
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig, default_metadata


def sim_config(vehicle: Any, config: RecorderConfig | None = None) -> RecorderConfig:
    """`config` with the vehicle's end-effector mount and camera frame bound."""
    mount = tuple(float(v) for v in vehicle.manipulator.mount_frd_m)
    base = config or RecorderConfig()
    cams = vehicle.cameras
    limit = frame_limit_bytes([(c.width_px, c.height_px) for c in (cams.stereo, cams.operator)])
    return RecorderConfig(
        **{
            **base.__dict__,
            "manipulator_offset_flu_m": (mount[0], -mount[1], -mount[2]),
            "max_frame_bytes": limit,
        }
    )


def sim_recorder(
    path: str | os.PathLike[str],
    vehicle: Any,
    vehicle_toml: str,
    scene_file: Path | None = None,
    mission_file: Path | None = None,
    config: RecorderConfig | None = None,
    force: bool = False,
    inputs: Iterable[str | os.PathLike[str] | None] = (),
    live: LiveHub | None = None,
) -> FlightRecorder:
    """A recorder for a simulated flight: the effective vehicle file attached as
    vehicle.toml, the scene (and mission) files as given or the packaged defaults,
    the end-effector frame placed at the manipulator mount."""
    from importlib import resources

    cfg = sim_config(vehicle, config)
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
        live=live,
    )


def sim_log(recorder: FlightRecorder, echo: Callable[[str], None]) -> Callable[[str], None]:
    """The simulator's log callback, also writing each line to /events."""

    def log(line: str) -> None:
        echo(line)
        recorder.log_event(wall_time_ns(), INFO, "sim", line)

    return log


class _Discard(io.RawIOBase):
    """A stream that keeps nothing: the log of a flight shown live but not recorded."""

    def writable(self) -> bool:
        return True

    def write(self, data: Any) -> int:
        return len(data)


def live_only_recorder(
    folder: str | os.PathLike[str],
    vehicle: Any,
    live: LiveHub,
    config: RecorderConfig | None = None,
) -> FlightRecorder:
    """`airobots sim --live` without --record: the recorder's decoding feeds the live views
    and its MCAP goes nowhere (a placeholder file in `folder`, a scratch folder)."""
    return FlightRecorder(
        Path(folder) / "live.mcap",
        sim_config(vehicle, config),
        metadata=default_metadata("sim"),
        sink_factory=lambda _: McapSink(
            stream=cast(IO[bytes], _Discard()), compression="none", policy=ChunkPolicy(fsync=False)
        ),
        live=live,
    )
