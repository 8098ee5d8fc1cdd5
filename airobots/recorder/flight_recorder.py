"""FlightRecorder: every datagram of a flight, raw and decoded, into MCAP.

Datagrams come in one at a time (`record`, the simulator's packet tap, a
socket loop, a capture importer) and are processed in small batches, so that
decoding and protobuf encoding run as numpy vector operations. A batch is
processed when it holds `batch_max` datagrams or is `batch_age_ns` old, and
MCAP chunks close at least every 0.5 s, so a killed recorder loses under a
second.
"""

from __future__ import annotations

import fnmatch
import os
import platform
import socket
import struct
import sys
import threading
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from airobots import PROTOCOL_VERSION, __version__
from airobots.clock import Clock, MonotonicClock, wall_time_ns
from airobots.codecs import (
    PACKET_CLASSES,
    ButtonEdges,
    Frame,
    FrameAssembler,
    ImageFragment,
    PacketType,
    SimCommand,
    Waypoints,
    decode,
    decode_batch,
    record_dtype,
)
from airobots.errors import LogError, PacketError
from airobots.fingerprint import FINGERPRINT_METADATA, platform_fingerprint
from airobots.recorder import layout, schemas, wire_pb
from airobots.recorder.mcap_out import ChunkPolicy, McapSink
from airobots.recorder.pose import ee_pose_flu, pose_zup_from_ned

Address = tuple[str, int]
NO_ADDRESS: Address = ("", 0)
# a datagram waiting for its batch: (direction or None, data, source, destination, time ns)
_Pending = tuple[str | None, bytes, Address, Address, int]
# a message to write: (topic, schema name, serialized body)
_Message = tuple[str, str, bytes]
IMAGE_FORMATS = ("raw", "png", "jpeg")
VEHICLE_COMMANDS = (PacketType.WRENCH, PacketType.CINPUTS)

# foxglove.RawImage width, height and step are fixed32 fields (2, 3, 5)
_RAW_IMAGE_SIZE = struct.Struct("<BIBI")
_RAW_IMAGE_STEP = struct.Struct("<BI")

# foxglove.Log levels
DEBUG, INFO, WARNING, ERROR = 1, 2, 3, 4


@dataclass(frozen=True)
class RecorderConfig:
    """How a flight is written. Times in ns, sizes in bytes."""

    compression: str = "zstd"
    image_format: str = "raw"  # raw -> foxglove.RawImage; png, jpeg -> foxglove.CompressedImage
    jpeg_quality: int = 90
    decoded: bool = True  # False: raw channels only
    ports: frozenset[int] = frozenset()  # keep only datagrams from or to these; empty = all
    include: tuple[str, ...] = ()  # topic glob patterns; empty = all
    exclude: tuple[str, ...] = ()
    batch_max: int = 1024
    batch_age_ns: int = 100_000_000
    chunk: ChunkPolicy = field(default_factory=ChunkPolicy)
    split_bytes: int | None = None
    split_duration_ns: int | None = None
    watchdog_ns: int = 500_000_000  # vehicle command silence that counts as a watchdog event
    rejection_events_per_s: int = 20  # per reason, so a flood cannot fill the log with text
    manipulator_offset_flu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if self.image_format not in IMAGE_FORMATS:
            raise LogError(
                f"image format must be one of {', '.join(IMAGE_FORMATS)}, got {self.image_format!r}"
            )


@dataclass
class RecordStats:
    """Counters of one recording, printed as its summary."""

    datagrams: int = 0
    skipped: int = 0  # not on the configured ports
    bytes_in: int = 0
    by_topic: dict[str, int] = field(default_factory=dict)
    rejected: dict[str, int] = field(default_factory=dict)
    frames: int = 0
    frames_dropped: int = 0
    frames_incomplete: int = 0
    events: int = 0
    files: list[str] = field(default_factory=list)
    first_ns: int | None = None
    last_ns: int | None = None

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary."""
        duration = (
            (self.last_ns - self.first_ns) / 1e9
            if self.first_ns is not None and self.last_ns is not None
            else 0.0
        )
        return {
            "datagrams": self.datagrams,
            "skipped": self.skipped,
            "bytes": self.bytes_in,
            "duration_s": duration,
            "rejected": dict(self.rejected),
            "frames": self.frames,
            "frames_dropped": self.frames_dropped,
            "frames_incomplete": self.frames_incomplete,
            "events": self.events,
            "files": list(self.files),
        }


_WIDTH = {t: getattr(PACKET_CLASSES[t], "WIDTH", 32) for t in PacketType}
_TYPE16: dict[int, PacketType] = {int(t): t for t in PacketType if _WIDTH[t] == 16}
_TYPE32_BY_ID: dict[int, PacketType] = {int(t): t for t in PacketType if _WIDTH[t] == 32}
_HEAD16 = struct.Struct("<HH")
_TYPE32 = struct.Struct("<I")


def claimed_type(data: bytes) -> PacketType | None:
    """The packet type a datagram's Type field names, whatever else is wrong with it.

    Unlike `codecs.peek_type` a wrong Length does not hide the type, so a
    WRENCH with a bad Length is kept on /raw/<dir>/WRENCH with its reason.
    """
    n = len(data)
    if n < 4:
        return None
    second = _HEAD16.unpack_from(data)[1]
    if second:
        return _TYPE16.get(second)
    return _TYPE32_BY_ID.get(_TYPE32.unpack_from(data, 4)[0]) if n >= 8 else None


def default_metadata(mode: str, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """The metadata record: versions, command line, host, start time."""
    meta = {
        "software": "airobots",
        "software_version": __version__,
        "protocol_version": PROTOCOL_VERSION,
        "command_line": " ".join([Path(sys.argv[0]).name, *sys.argv[1:]]),
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "mode": mode,
        "start_time_ns": str(wall_time_ns()),
        "world_frame": f"{layout.WORLD_FRAME}: z-up NWU (x north, y west, z up)",
        "body_frame": f"{layout.BODY_FRAME}: FLU",
    }
    meta.update(extra or {})
    return meta


def _media_type(path: Path) -> str:
    return {".toml": "application/toml", ".json": "application/json", ".csv": "text/csv"}.get(
        path.suffix.lower(), "application/octet-stream"
    )


class FlightRecorder:
    """Records datagrams into one MCAP file per flight (or a numbered series when splitting).

    `record(direction, data, src, dst, time_ns)` has the simulator's packet-tap
    signature; `direction` is 'in' (to the vehicle) or 'out' (from it), None
    for its packet type's nominal direction. Times are ns on the caller's
    clock (wall time for live capture). Thread-safe: one lock serializes callers.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        config: RecorderConfig | None = None,
        *,
        metadata: Mapping[str, str] | None = None,
        attachments: Iterable[str | os.PathLike[str] | tuple[str, bytes]] = (),
        clock: Clock | None = None,
        sink_factory: Callable[[str], McapSink] | None = None,
    ) -> None:
        self.config = config or RecorderConfig()
        self.path = Path(path)
        self._clock = clock or MonotonicClock()
        # the versions, host and command line always; the caller's keys on top
        self._metadata = {**default_metadata("api"), **(metadata or {})}
        self._attachments: list[tuple[str, str, bytes, int]] = []
        for item in attachments:
            if isinstance(item, tuple):  # (name, bytes): a file made in memory
                name, blob = item
                self._attachments.append((name, _media_type(Path(name)), bytes(blob), 0))
                continue
            p = Path(item)
            try:
                data = p.read_bytes()
            except OSError as err:
                raise LogError(f"cannot attach {p}: {err.strerror or err}") from err
            self._attachments.append((p.name, _media_type(p), data, int(p.stat().st_mtime_ns)))
        self._sink_factory = sink_factory or (
            lambda p: McapSink(p, compression=self.config.compression, policy=self.config.chunk)
        )
        self.stats = RecordStats()
        self._pending: list[_Pending] = []
        self._pending_since: int | None = None
        self._assembler = FrameAssembler()
        self._edges: dict[PacketType, ButtonEdges] = {}
        self._last_command_ns: int | None = None
        self._last_pose_ned: tuple[float, float, float] | None = None
        self._watchdog_fired = False
        self._reject_window: dict[str, tuple[int, int]] = {}
        self._flows: dict[
            tuple[Address, Address, str | None, PacketType | None], tuple[bytes, str, str, str]
        ] = {}
        self._topic_ok: dict[str, bool] = {}
        self._file_index = 0
        self._file_start_ns: int | None = None
        self.error: LogError | None = None
        self.closed = False
        # the simulator's loop and a controller thread may both feed one recorder
        self._lock = threading.RLock()
        self._sink: McapSink = self._open_sink()

    # -- files -----------------------------------------------------------------------

    def _file_name(self) -> str:
        if self.config.split_bytes is None and self.config.split_duration_ns is None:
            return str(self.path)
        return str(
            self.path.with_name(
                f"{self.path.stem}_{self._file_index:03d}{self.path.suffix or '.mcap'}"
            )
        )

    def _open_sink(self) -> McapSink:
        name = self._file_name()
        try:
            sink = self._sink_factory(name)
        except OSError as err:
            raise LogError(f"cannot create {name}: {err.strerror or err}") from err
        self._channels: dict[str, int] = {}
        self._schema_ids: dict[str, int] = {}
        meta = dict(self._metadata, file_index=str(self._file_index))
        sink.add_metadata(layout.METADATA_NAME, meta)
        # the machine's numerics, so that an exact re-fly elsewhere can tell why it differs
        sink.add_metadata(FINGERPRINT_METADATA, platform_fingerprint())
        now = wall_time_ns()
        for name_, media, data, created in self._attachments:
            sink.add_attachment(name_, media, data, log_time_ns=now, create_time_ns=created)
        self.stats.files.append(name)
        self._file_start_ns = None
        return sink

    def _maybe_split(self, time_ns: int) -> None:
        cfg = self.config
        if self._file_start_ns is None:
            self._file_start_ns = time_ns
        too_big = cfg.split_bytes is not None and self._sink.bytes_written >= cfg.split_bytes
        too_old = (
            cfg.split_duration_ns is not None
            and time_ns - self._file_start_ns >= cfg.split_duration_ns
        )
        if too_big or too_old:
            self._count_topics()
            self._sink.close()
            self._file_index += 1
            self._sink = self._open_sink()
            self._file_start_ns = time_ns

    def _count_topics(self) -> None:
        for topic, n in self._sink.topic_counts().items():
            self.stats.by_topic[topic] = self.stats.by_topic.get(topic, 0) + n

    def _channel(self, topic: str, schema_name: str) -> int:
        """Channel id of a topic (registered on first use); 0 if the topic is filtered out."""
        cid = self._channels.get(topic)
        if cid is not None:
            return cid
        ok = self._topic_ok.get(topic)
        if ok is None:
            cfg = self.config
            ok = (
                not cfg.include or any(fnmatch.fnmatchcase(topic, p) for p in cfg.include)
            ) and not any(fnmatch.fnmatchcase(topic, p) for p in cfg.exclude)
            self._topic_ok[topic] = ok
        if not ok:
            self._channels[topic] = 0
            return 0
        sid = self._schema_ids.get(schema_name)
        if sid is None:
            blob = schemas.schema_blob(schema_name)
            sid = self._sink.add_schema(blob.name, blob.encoding, blob.data)
            self._schema_ids[schema_name] = sid
        cid = self._sink.add_channel(topic, sid, "protobuf")
        self._channels[topic] = cid
        return cid

    def _emit(self, topic: str, schema_name: str, time_ns: int, data: bytes) -> None:
        cid = self._channel(topic, schema_name)
        if cid:
            self._sink.add_message(cid, time_ns, data)

    # -- input -----------------------------------------------------------------------

    def record(
        self,
        direction: str | None,
        data: bytes,
        src: Address = NO_ADDRESS,
        dst: Address = NO_ADDRESS,
        time_ns: int | None = None,
    ) -> None:
        """Take one datagram as it crossed the wire; `time_ns` its receive time (ns)."""
        if self.error is not None or self.closed:
            return
        ports = self.config.ports
        if ports and src[1] not in ports and dst[1] not in ports:
            self.stats.skipped += 1
            return
        t = wall_time_ns() if time_ns is None else time_ns
        with self._lock:
            pending = self._pending
            pending.append((direction, bytes(data), src, dst, t))
            if len(pending) == 1:
                self._pending_since = self._clock.now_ns()
            if (
                len(pending) >= self.config.batch_max
                or t - pending[0][4] >= self.config.batch_age_ns
            ):
                self._guarded(self._process)

    # the simulator's tap and socket loops call the recorder by this name too
    __call__ = record

    def log_event(self, time_ns: int, level: int, name: str, message: str) -> None:
        """An event (mode change, watchdog, ...) as foxglove.Log on /events; level 1..5."""
        if self.error is not None or self.closed:
            return
        with self._lock:
            self._guarded(self._process)
            self._guarded(lambda: self._event(time_ns, level, name, message))

    def attach(self, name: str, media_type: str, data: bytes, time_ns: int | None = None) -> None:
        """Store a file made in memory (an importer's plan, ...) in the log and any split file."""
        if self.error is not None or self.closed:
            return
        t = wall_time_ns() if time_ns is None else time_ns
        blob = bytes(data)
        self._attachments.append((name, media_type, blob, t))
        self._sink.add_attachment(name, media_type, blob, log_time_ns=t, create_time_ns=t)

    def tick(self, time_ns: int | None = None) -> None:
        """Call when idle: processes a batch that has waited `batch_age_ns` on the
        recorder's clock and closes an old chunk. `time_ns`, on the clock of the
        datagrams' receive times, lets the watchdog fire during a silence."""
        with self._lock:
            self._tick(time_ns)

    def _tick(self, time_ns: int | None) -> None:
        if self.error is not None or self.closed:
            return
        now = self._clock.now_ns()
        if (
            self._pending
            and self._pending_since is not None
            and now - self._pending_since >= self.config.batch_age_ns
        ):
            self._guarded(self._process)
        last = self._last_command_ns
        if (
            time_ns is not None
            and last is not None
            and not self._watchdog_fired
            and not self._pending
            and time_ns - last >= self.config.watchdog_ns
        ):
            self._watchdog_fired = True
            silence = self.config.watchdog_ns / 1e9
            self._guarded(
                lambda: self._event(
                    time_ns, WARNING, "watchdog", f"no vehicle command for {silence:g} s"
                )
            )
        self._guarded(lambda: self._sink.tick(now))

    def _guarded(self, action: Callable[[], None]) -> None:
        try:
            action()
        except LogError as err:
            self.error = err
            self._pending.clear()
            raise

    # -- batch processing ------------------------------------------------------------

    def _process(self) -> None:
        batch = self._pending
        if not batch:
            return
        self._pending = []
        self._pending_since = None
        n = len(batch)
        types: list[PacketType | None] = [claimed_type(item[1]) for item in batch]
        reasons: list[str | None] = [None] * n
        messages: list[str] = [""] * n
        decoded: list[list[_Message]] = [[] for _ in range(n)]
        groups: dict[PacketType | None, list[int]] = {}
        for i, ptype in enumerate(types):
            groups.setdefault(ptype, []).append(i)
        for ptype, positions in groups.items():
            if ptype is None or ptype in (PacketType.WAYPOINTS, PacketType.IMAGE):
                self._decode_one_by_one(ptype, positions, batch, reasons, messages, decoded)
            else:
                self._decode_vector(ptype, positions, batch, reasons, messages, decoded)
        self._write_batch(batch, types, reasons, messages, decoded)

    def _decode_one_by_one(
        self,
        ptype: PacketType | None,
        positions: list[int],
        batch: list[_Pending],
        reasons: list[str | None],
        messages: list[str],
        decoded: list[list[_Message]],
    ) -> None:
        for i in positions:
            t = batch[i][4]
            try:
                packet = decode(batch[i][1])
            except PacketError as err:
                reasons[i], messages[i] = err.reason, str(err)
                continue
            if not self.config.decoded:
                if isinstance(packet, ImageFragment):
                    self._feed_image(packet, t, decoded[i], publish=False)
                continue
            if isinstance(packet, Waypoints):
                decoded[i].append(
                    (
                        layout.decoded_topic(PacketType.WAYPOINTS),
                        schemas.WAYPOINT_LIST,
                        schemas.waypoints_message(packet),
                    )
                )
                decoded[i].append(
                    (
                        layout.TOPIC_WAYPOINTS,
                        "foxglove.PosesInFrame",
                        _waypoint_poses(packet, t, None),
                    )
                )
                decoded[i].append(
                    (
                        layout.TOPIC_PLANNED_PATH,
                        "foxglove.PosesInFrame",
                        _waypoint_poses(packet, t, self._last_pose_ned),
                    )
                )
            elif isinstance(packet, ImageFragment):
                header = np.array([packet.raw()], dtype=record_dtype(PacketType.IMAGE))
                decoded[i].append(
                    (
                        layout.decoded_topic(PacketType.IMAGE),
                        schemas.packet_message_name(PacketType.IMAGE),
                        schemas.fixed_layout(PacketType.IMAGE).encode(header)[0],
                    )
                )
                self._feed_image(packet, t, decoded[i], publish=True)

    def _feed_image(
        self,
        fragment: ImageFragment,
        time_ns: int,
        out: list[_Message],
        publish: bool,
    ) -> None:
        dropped_before = self._assembler.frames_dropped
        frame = self._assembler.feed(fragment)
        self.stats.frames_dropped += self._assembler.frames_dropped - dropped_before
        if frame is None:
            return
        self.stats.frames += 1
        if publish:
            out.append(self._image_message(frame, time_ns))

    def _image_message(self, frame: Frame, time_ns: int) -> _Message:
        topic = layout.camera_topic(frame.camera)
        frame_id = layout.camera_frame(frame.camera)
        stamp = wire_pb.timestamp_field(1, time_ns)
        fmt = self.config.image_format
        if fmt == "raw":
            body = (
                stamp
                + _RAW_IMAGE_SIZE.pack(0x15, frame.width, 0x1D, frame.height)
                + wire_pb.length_delimited(4, b"rgba8")
                + _RAW_IMAGE_STEP.pack(0x2D, frame.width * 4)
                + wire_pb.length_delimited(6, frame.data)
                + wire_pb.length_delimited(7, frame_id.encode())
            )
            return topic, "foxglove.RawImage", body
        import cv2

        rgba = np.frombuffer(frame.data, dtype=np.uint8).reshape(frame.height, frame.width, 4)
        if fmt == "png":
            ok, enc = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
        else:
            ok, enc = cv2.imencode(
                ".jpg",
                cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGR),
                [cv2.IMWRITE_JPEG_QUALITY, self.config.jpeg_quality],
            )
        if not ok:
            raise LogError(f"OpenCV could not encode a {frame.width}x{frame.height} frame as {fmt}")
        body = (
            stamp
            + wire_pb.length_delimited(2, enc.tobytes())
            + wire_pb.length_delimited(3, fmt.encode())
            + wire_pb.length_delimited(4, frame_id.encode())
        )
        return topic.replace("/image", "/image/compressed"), "foxglove.CompressedImage", body

    def _decode_vector(
        self,
        ptype: PacketType,
        positions: list[int],
        batch: list[_Pending],
        reasons: list[str | None],
        messages: list[str],
        decoded: list[list[_Message]],
    ) -> None:
        size = getattr(PACKET_CLASSES[ptype], "SIZE", None)
        if not any(len(batch[i][1]) == size for i in positions):
            # nothing to vectorize (and decode_batch wants at least one row of the right size)
            self._decode_one_by_one(None, positions, batch, reasons, messages, decoded)
            return
        result = decode_batch(ptype, [batch[i][1] for i in positions])
        good = set(result.index.tolist())
        if len(good) != len(positions):
            for k, i in enumerate(positions):
                if k in good:
                    continue
                try:
                    decode(batch[i][1])
                    reasons[i], messages[i] = "bad_size", "rejected by the batch decoder"
                except PacketError as err:
                    reasons[i], messages[i] = err.reason, str(err)
        if len(result.records) == 0:
            return
        rec = result.records
        where = [positions[k] for k in result.index.tolist()]
        if ptype in VEHICLE_COMMANDS:
            self._command_seen([batch[i][4] for i in where])
        if ptype in (PacketType.JOYSTICK, PacketType.WRENCH):
            self._button_edges(
                ptype, rec["buttons"].tolist(), [batch[i][4] for i in where], decoded, where
            )
        elif ptype == PacketType.SIMCTL:
            for k, i in enumerate(where):
                cmd = int(rec["command"][k])
                name = SimCommand(cmd).name if cmd in SimCommand._value2member_map_ else str(cmd)
                decoded[i].append(
                    self._event_message(
                        batch[i][4], INFO, "simctl", f"SIMCTL {name} arg={int(rec['arg'][k])}"
                    )
                )
        if not self.config.decoded:
            return
        topic = layout.decoded_topic(ptype)
        schema = schemas.packet_message_name(ptype)
        for i, payload in zip(where, schemas.fixed_layout(ptype).encode(rec), strict=True):
            decoded[i].append((topic, schema, payload))
        times = [batch[i][4] for i in where]
        if ptype == PacketType.POSE:
            self._last_pose_ned = (
                float(rec["x_m"][-1]),
                float(rec["y_m"][-1]),
                float(rec["z_m"][-1]),
            )
            pos, quat = pose_zup_from_ned(
                rec["x_m"],
                rec["y_m"],
                rec["z_m"],
                rec["roll_rad"],
                rec["pitch_rad"],
                rec["yaw_rad"],
            )
            poses = wire_pb.poses_in_frame(times, layout.WORLD_FRAME, pos, quat)
            tfs = wire_pb.frame_transforms(times, layout.WORLD_FRAME, layout.BODY_FRAME, pos, quat)
            for i, p, tf in zip(where, poses, tfs, strict=True):
                decoded[i].append((layout.TOPIC_VEHICLE_POSE, "foxglove.PoseInFrame", p))
                decoded[i].append((layout.TOPIC_TF, "foxglove.FrameTransform", tf))
        elif ptype == PacketType.MSTATE:
            pos, quat = ee_pose_flu(
                rec["px_m"],
                rec["py_m"],
                rec["pz_m"],
                rec["yaw_rad"],
                self.config.manipulator_offset_flu_m,
            )
            poses = wire_pb.poses_in_frame(times, layout.BODY_FRAME, pos, quat)
            tfs = wire_pb.frame_transforms(times, layout.BODY_FRAME, layout.EE_FRAME, pos, quat)
            for i, p, tf in zip(where, poses, tfs, strict=True):
                decoded[i].append((layout.TOPIC_EE_POSE, "foxglove.PoseInFrame", p))
                decoded[i].append((layout.TOPIC_TF, "foxglove.FrameTransform", tf))

    def _command_seen(self, times: list[int]) -> None:
        for t in times:
            last = self._last_command_ns
            if (
                last is not None
                and t - last >= self.config.watchdog_ns
                and not self._watchdog_fired
            ):
                self._event(
                    t, WARNING, "watchdog", f"no vehicle command for {(t - last) / 1e9:.3f} s"
                )
            self._last_command_ns = t
            self._watchdog_fired = False

    def _button_edges(
        self,
        ptype: PacketType,
        buttons: list[int],
        times: list[int],
        decoded: list[list[_Message]],
        where: list[int],
    ) -> None:
        edges = self._edges.setdefault(ptype, ButtonEdges())
        for value, t, i in zip(buttons, times, where, strict=True):
            action = edges.update(int(value))
            if action is not None:
                decoded[i].append(
                    self._event_message(
                        t,
                        INFO,
                        "button",
                        f"{ptype.name} button {action.name} ({int(action)}) pressed",
                    )
                )

    def _event_message(self, time_ns: int, level: int, name: str, text: str) -> _Message:
        self.stats.events += 1
        body = (
            wire_pb.timestamp_field(1, time_ns)
            + b"\x10"
            + wire_pb.varint(level)
            + wire_pb.length_delimited(3, text.encode())
            + wire_pb.length_delimited(4, name.encode())
        )
        return layout.TOPIC_EVENTS, "foxglove.Log", body

    def _event(self, time_ns: int, level: int, name: str, text: str) -> None:
        topic, schema, body = self._event_message(time_ns, level, name, text)
        self._emit(topic, schema, time_ns, body)

    def _rejection_event(self, time_ns: int, reason: str, text: str, out: list[_Message]) -> None:
        second, count = self._reject_window.get(reason, (-1, 0))
        now_s = time_ns // 1_000_000_000
        count = count + 1 if now_s == second else 1
        self._reject_window[reason] = (now_s, count)
        if count <= self.config.rejection_events_per_s:
            out.append(self._event_message(time_ns, WARNING, "rejected", f"{reason}: {text}"))

    def _write_batch(
        self,
        batch: list[_Pending],
        types: list[PacketType | None],
        reasons: list[str | None],
        messages: list[str],
        decoded: list[list[_Message]],
    ) -> None:
        stats = self.stats
        if stats.first_ns is None:
            stats.first_ns = batch[0][4]
        self._maybe_split(batch[0][4])
        channels = self._channels
        out: list[tuple[int, int, bytes]] = []
        add = out.append
        flows = self._flows
        raw_datagram = wire_pb.raw_datagram
        valid = wire_pb.VALID_TRUE
        size = 0
        for i, (direction, data, src, dst, t) in enumerate(batch):
            ptype = types[i]
            flow = flows.get((src, dst, direction, ptype))
            if flow is None:
                flow = self._flow(src, dst, direction, ptype)
            route, topic, direction_name, type_name = flow
            reason = reasons[i]
            if reason is None:
                validity = valid
            else:
                validity = wire_pb.raw_validity(reason)
                stats.rejected[reason] = stats.rejected.get(reason, 0) + 1
                self._rejection_event(
                    t,
                    reason,
                    f"{type_name} {direction_name} from {src[0]}:{src[1]}: {messages[i]}",
                    decoded[i],
                )
            cid = channels.get(topic)
            if cid is None:
                cid = self._channel(topic, schemas.RAW_DATAGRAM)
            if cid:
                add((cid, t, raw_datagram(data, t, route, validity)))
            for dtopic, schema, payload in decoded[i]:
                cid = channels.get(dtopic)
                if cid is None:
                    cid = self._channel(dtopic, schema)
                if cid:
                    add((cid, t, payload))
            size += len(data)
        self._sink.add_messages(out)
        last = max(item[4] for item in batch)
        if stats.last_ns is None or last > stats.last_ns:
            stats.last_ns = last
        stats.bytes_in += size
        stats.datagrams += len(batch)

    def _flow(
        self, src: Address, dst: Address, direction: str | None, ptype: PacketType | None
    ) -> tuple[bytes, str, str, str]:
        """(RawDatagram tail, raw topic, direction, type name) of one flow, cached."""
        type_name = ptype.name if ptype is not None else layout.UNKNOWN_TYPE
        resolved = direction
        if resolved is None:
            resolved = layout.NOMINAL_DIRECTION[ptype] if ptype is not None else layout.IN
        flow = (
            wire_pb.raw_route(src, dst, resolved, type_name),
            layout.raw_topic(resolved, type_name),
            resolved,
            type_name,
        )
        self._flows[(src, dst, direction, ptype)] = flow
        return flow

    # -- closing ---------------------------------------------------------------------

    def flush(self) -> None:
        """Process what is pending and write it to disk now."""
        with self._lock:
            self._flush()

    def _flush(self) -> None:
        if self.error is None and not self.closed:
            self._guarded(self._process)
            self._guarded(self._sink.flush)

    def close(self) -> RecordStats:
        """Process what is pending, write the summary and close the file(s)."""
        with self._lock:
            return self._close()

    def _close(self) -> RecordStats:
        if self.closed:
            return self.stats
        try:
            if self.error is None:
                self._guarded(self._process)
                self._count_topics()
                self._sink.close()
            else:
                self._sink.abandon()
        finally:
            self.closed = True
        self.stats.frames_incomplete = self._assembler.incomplete
        return self.stats

    def __enter__(self) -> FlightRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _waypoint_poses(
    packet: Waypoints, time_ns: int, start_ned: tuple[float, float, float] | None
) -> bytes:
    """foxglove.PosesInFrame through the released waypoints in the z-up world,
    starting from `start_ned` (the vehicle's last position) when given."""
    from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame

    msg = PosesInFrame(frame_id=layout.WORLD_FRAME)
    msg.timestamp.FromNanoseconds(time_ns)
    points = [(w.x_m, w.y_m, w.z_m, w.yaw_rad) for w in packet.waypoints]
    if start_ned is not None and points:
        points.insert(0, (*start_ned, points[0][3]))
    if points:
        arr = np.array(points, dtype=np.float64)
        zeros = np.zeros(len(arr))
        pos, quat = pose_zup_from_ned(arr[:, 0], arr[:, 1], arr[:, 2], zeros, zeros, arr[:, 3])
        for p, q in zip(pos.tolist(), quat.tolist(), strict=True):
            pose = msg.poses.add()
            pose.position.x, pose.position.y, pose.position.z = p
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
    return msg.SerializeToString()
