"""`airobots import`: captures and foreign logs into flight MCAP files, by file extension.

`IMPORTERS` maps a lower-case extension (with the dot) to a function
`(source path, recorder) -> ImportReport` that feeds the recorder. The
recorder owns the output file; `import_file` opens and closes it. Other
layers add their formats here (the viewers add .ulg and .csv).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from airobots.codecs import Pose
from airobots.codecs.timestamps import ticks_from_ns
from airobots.errors import LogError, PacketError
from airobots.recorder.flight_recorder import (
    MAX_LOG_TIME_NS,
    FlightRecorder,
    RecorderConfig,
    default_metadata,
)


@dataclass
class ImportReport:
    """What an importer read and what it skipped."""

    source: str
    format: str
    frames_read: int = 0  # link-layer frames, log rows, ...
    datagrams: int = 0  # handed to the recorder
    skipped: dict[str, int] = field(default_factory=dict)  # reason -> count
    first_ns: int | None = None
    last_ns: int | None = None

    def skip(self, reason: str, n: int = 1) -> None:
        """Count something not imported."""
        self.skipped[reason] = self.skipped.get(reason, 0) + n

    def recorded(self, time_ns: int) -> None:
        """Count a datagram handed to the recorder at `time_ns` (ns)."""
        self.datagrams += 1
        if self.first_ns is None:
            self.first_ns = time_ns
        self.last_ns = time_ns

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready report."""
        return {
            "source": self.source,
            "format": self.format,
            "frames_read": self.frames_read,
            "datagrams": self.datagrams,
            "skipped": dict(self.skipped),
            "first_ns": self.first_ns,
            "last_ns": self.last_ns,
        }


def log_time_ok(time_ns: int) -> bool:
    """True when an MCAP log can hold `time_ns` (uint64 ns since the epoch)."""
    return 0 <= time_ns <= MAX_LOG_TIME_NS


def record_pose(
    recorder: FlightRecorder,
    report: ImportReport,
    time_ns: int,
    pos_ned_m: tuple[float, float, float],
    euler_zyx_rad: tuple[float, float, float],
    ticks: int | None = None,
) -> None:
    """One POSE (NED position in m; roll, pitch, yaw in rad) received at `time_ns` into
    `recorder`, its Timestamp `ticks` (1e-4 s; None: `time_ns`'s, the source has no clock
    of its own); one the packet cannot hold is skipped as out_of_range, one at a time
    a log cannot hold as time_out_of_range."""
    if not log_time_ok(time_ns):
        report.skip("time_out_of_range")
        return
    stamp = ticks_from_ns(time_ns, 32) if ticks is None else ticks
    try:
        data = Pose(*pos_ned_m, *euler_zyx_rad, stamp).pack()
    except PacketError:
        report.skip("out_of_range")
        return
    recorder.record("out", data, time_ns=time_ns)
    report.recorded(time_ns)


Importer = Callable[..., ImportReport]  # (source path, recorder, **options)


def _no_options(options: dict[str, Any], fmt: str) -> None:
    if options:
        raise LogError(f"{', '.join(sorted(options))}: not an option of {fmt} imports")


def _pcap(path: Path, recorder: FlightRecorder, **options: Any) -> ImportReport:
    from airobots.recorder.importers.pcap import import_pcap

    _no_options(options, "capture")
    return import_pcap(path, recorder)


def _ulog(path: Path, recorder: FlightRecorder, **options: Any) -> ImportReport:
    from airobots.recorder.importers.ulog import import_ulog

    _no_options(options, "ULog")
    return import_ulog(path, recorder)


def _optitrack(path: Path, recorder: FlightRecorder, **options: Any) -> ImportReport:
    from airobots.recorder.importers.optitrack import import_optitrack

    return import_optitrack(path, recorder, **options)


def _ros2(path: Path, recorder: FlightRecorder, **options: Any) -> ImportReport:
    from airobots.recorder.importers.ros2 import import_ros2

    return import_ros2(path, recorder, **options)


def _ros2_check(path: Path, **options: Any) -> None:
    from airobots.recorder.importers.ros2 import check_ros2

    check_ros2(path, **options)


ROS2_FOLDER = ".ros2"  # the key of a rosbag2 folder (metadata.yaml and its storage files)
# extension -> a check run before the output is opened, so a bad choice writes no file
PREFLIGHT: dict[str, Callable[..., None]] = {".mcap": _ros2_check, ROS2_FOLDER: _ros2_check}

# extension -> importer; the viewers layer registers ".ulg" and ".csv"
IMPORTERS: dict[str, Importer] = {
    ".pcap": _pcap,
    ".pcapng": _pcap,
    ".cap": _pcap,
    ".ulg": _ulog,
    ".csv": _optitrack,
    ".mcap": _ros2,  # a ROS 2 .mcap file (an airobots log has no ROS 2 topic to import)
    ROS2_FOLDER: _ros2,
}


def import_file(
    source: str | os.PathLike[str],
    output: str | os.PathLike[str],
    config: RecorderConfig | None = None,
    attachments: list[str] | None = None,
    options: dict[str, Any] | None = None,
    force: bool = False,
) -> tuple[ImportReport, FlightRecorder]:
    """Import `source` into the MCAP file `output` with the importer of its extension;
    `options` go to the importer as keywords (OptiTrack: rigid_body, up_axis; ROS 2:
    pose_topic, frame, progress). A folder is a rosbag2 bag.

    The output follows airobots.outputs (never the source or an attachment, an
    existing file only with `force`); a source that gives no usable datagram, or
    an importer that fails, leaves no output file and an existing one untouched."""
    src = Path(source)
    ext = ROS2_FOLDER if src.is_dir() else src.suffix.lower()
    importer = IMPORTERS.get(ext)
    if importer is None:
        known = ", ".join(sorted(IMPORTERS))
        raise LogError(
            f"cannot import {src.name}: unknown extension {ext or '(none)'}; known: {known}"
        )
    if not (src.is_file() or (ext == ROS2_FOLDER and (src / "metadata.yaml").is_file())):
        what = "no metadata.yaml in the folder" if src.is_dir() else "no such file"
        raise LogError(f"cannot import {src}: {what}")
    preflight = PREFLIGHT.get(ext)
    if preflight is not None:
        preflight(src, **(options or {}))
    recorder = FlightRecorder(
        output,
        config,
        metadata=default_metadata("import", {"source_file": str(src), "source_format": ext[1:]}),
        attachments=attachments or [],
        force=force,
        inputs=[src],
    )
    try:
        report = importer(src, recorder, **(options or {}))
        recorder.flush()
    except BaseException:
        recorder.discard()
        raise
    if report.datagrams == 0:
        recorder.discard()
        skipped = ", ".join(f"{k}={v}" for k, v in sorted(report.skipped.items())) or "nothing"
        raise LogError(
            f"{src.name}: no usable datagram in {report.frames_read} frames "
            f"(skipped {skipped}); no file written"
        )
    recorder.close()
    return report, recorder
