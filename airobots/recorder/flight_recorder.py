"""FlightRecorder: every datagram of a flight, raw and decoded, into MCAP.

Datagrams come in one at a time (`record`, the simulator's packet tap, a
socket loop, a capture importer) and are processed in small batches, so that
decoding and protobuf encoding run as numpy vector operations. A batch is
processed when it holds `batch_max` datagrams or is `batch_age_ns` old, and
MCAP chunks close at least every 0.5 s, so a killed recorder loses under a
second.
"""

from __future__ import annotations

import contextlib
import dataclasses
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
from typing import Any, NamedTuple

import numpy as np

from airobots import PROTOCOL_VERSION, __version__
from airobots.clock import Clock, MonotonicClock, wall_time_ns
from airobots.codecs import (
    PACKET_CLASSES,
    PACKET_FACTS,
    ImageFragment,
    PacketType,
    Waypoints,
    decode,
    decode_batch,
    record_dtype,
)
from airobots.codecs.images import HARD_MAX_FRAME_BYTES
from airobots.errors import AirobotsError, LogError, PacketError
from airobots.fingerprint import FINGERPRINT_METADATA, platform_fingerprint
from airobots.log import layout, schemas, wire_pb
from airobots.log.live import LiveBatch, LiveHub
from airobots.log.mcap_out import ChunkPolicy, McapSink
from airobots.log.pieces import pieces_of
from airobots.outputs import OutputPolicy, PendingOutput
from airobots.recorder.derived import (
    Message,
    ee_pose_messages,
    vehicle_pose_messages,
    waypoint_poses_message,
    waypoints_messages,
)
from airobots.recorder.events import FlightEvents
from airobots.recorder.images import IMAGE_FORMATS, CameraFrames
from airobots.recorder.piece_closer import PieceCloser

Address = tuple[str, int]
NO_ADDRESS: Address = ("", 0)


class Pending(NamedTuple):
    """A datagram waiting for its batch."""

    direction: str | None  # 'in', 'out' or None (told by its type)
    data: bytes
    src: Address
    dst: Address
    time_ns: int  # receive time
    verdict: str | None = None  # the receiver's rejection reason (foreign_source, ...)


@dataclass
class Batch:
    """Datagrams processed together and, per datagram, what decoding found."""

    items: list[Pending]
    types: list[PacketType | None]  # what its Type field claims
    reasons: list[str | None]  # why it is rejected; None: valid
    messages: list[str]  # the rejection's text
    decoded: list[list[Message]]  # what is written beside it

    @classmethod
    def of(cls, items: list[Pending]) -> Batch:
        """A batch of `items`, nothing decoded yet."""
        n = len(items)
        return cls(
            items,
            [claimed_type(item.data) for item in items],
            [None] * n,
            [""] * n,
            [[] for _ in range(n)],
        )


VEHICLE_COMMANDS = (PacketType.WRENCH, PacketType.CINPUTS)

# MCAP log times are uint64 ns since the epoch: up to the year 2554
MAX_LOG_TIME_NS = (1 << 64) - 1
_TIME_RANGE = "0 .. 2^64-1 ns since 1970, up to the year 2554"

# a piece of a --split-size recording is written in about this many chunks
SPLIT_STEPS = 50
# ... and batches of datagrams: a batch's messages (raw, decoded, poses) take about 4 times
# its datagram bytes in the file, and a piece closes within half a batch of the size asked
SPLIT_BATCHES = 200
MESSAGE_RECORD_BYTES = 31  # an MCAP Message record's opcode, length, channel, sequence, times
RAW_DATAGRAM_EXTRA_BYTES = 48  # a RawDatagram's fields beside the data (keys, time, route)

CAMERA_PREFIX = "/camera/"
LIVE_METADATA_NAME = "airobots.live"  # what the live views dropped, per sink and topic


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
    # vehicle command silence that counts as a watchdog event; None: none (lockstep, where a
    # slow step is no silence of the ground station)
    watchdog_ns: int | None = 500_000_000
    rejection_events_per_s: int = 20  # per reason, so a flood cannot fill the log with text
    manipulator_offset_flu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    max_frame_bytes: int = HARD_MAX_FRAME_BYTES  # camera frames above this are rejected
    # a datagram of these types processes its batch at once: live views get POSE within ms
    flush_types: frozenset[PacketType] = frozenset()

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
    # the image channel's bounds (codecs.images.FrameAssembler), by reason
    frames_dropped_by_reason: dict[str, int] = field(default_factory=dict)
    fragments_rejected: dict[str, int] = field(default_factory=dict)
    events: int = 0
    files: list[str] = field(default_factory=list)
    # live views (recorder.live): messages dropped per sink and topic, why a sink stopped
    live_dropped: dict[str, dict[str, int]] = field(default_factory=dict)
    live_errors: dict[str, str] = field(default_factory=dict)
    first_ns: int | None = None
    last_ns: int | None = None
    # an interrupted or failed recording: its last file, left at its side name (not renamed)
    partial: str | None = None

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
            "frames_dropped_by_reason": dict(self.frames_dropped_by_reason),
            "fragments_rejected": dict(self.fragments_rejected),
            "events": self.events,
            "files": list(self.files),
            **({"live_dropped": self.live_dropped} if self.live_dropped else {}),
            **({"live_errors": self.live_errors} if self.live_errors else {}),
        }


_WIDTH = {t: f.width for t, f in PACKET_FACTS.items()}
_TYPE16: dict[int, PacketType] = {int(t): t for t in PacketType if _WIDTH[t] == 16}
_TYPE32_BY_ID: dict[int, PacketType] = {int(t): t for t in PacketType if _WIDTH[t] == 32}
_HEAD16 = struct.Struct("<HH")
_TYPE32 = struct.Struct("<I")


def _receiver_text(data: bytes) -> str:
    """A receiver's rejection's text: the codec's, if the datagram does not decode either."""
    try:
        decode(data)
    except PacketError as err:
        return str(err)
    return "rejected by its receiver"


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
        force: bool = False,
        inputs: Iterable[str | os.PathLike[str]] = (),
        live: LiveHub | None = None,
    ) -> None:
        self.config = config or RecorderConfig()
        # live views: handed every batch without waiting; closed with the recorder
        self.live = live
        self.path = Path(path)
        attachments = list(attachments)
        # airobots.outputs: each file is written beside its name and renamed when
        # complete; an attachment or input is never an output; an existing file
        # is replaced only with `force`
        self._outputs = OutputPolicy.of(
            [*(a for a in attachments if not isinstance(a, tuple)), *inputs], force
        )
        self._file_index = 0
        self._check_outputs()
        self._out: PendingOutput | None = None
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
        chunk = self.config.chunk
        split = self.config.split_bytes
        if split is not None:
            # small chunks and batches, so a piece closes within 2 % of the size asked
            chunk = dataclasses.replace(
                chunk, max_bytes=min(chunk.max_bytes, max(4096, split // SPLIT_STEPS))
            )
        # the files are fsync'd by the closer's thread (`_maybe_sync`, below) when the policy
        # asks for it: the sinks, on the caller's thread, only flush each chunk to the OS
        # (all a SIGKILL needs)
        self._syncs = chunk.fsync
        self._chunk_policy = dataclasses.replace(chunk, fsync=False)
        self._pending_bytes = 0  # datagram bytes waiting for their batch
        self._batch_bytes = split // SPLIT_BATCHES if split is not None else 1 << 62
        self._sink_factory = sink_factory or (
            lambda p: McapSink(p, compression=self.config.compression, policy=self._chunk_policy)
        )
        self.stats = RecordStats()
        self._pending: list[Pending] = []
        self._pending_since: int | None = None
        cfg = self.config
        self._frames = CameraFrames(
            cfg.max_frame_bytes, cfg.image_format, cfg.jpeg_quality, self.stats, live
        )
        self._events = FlightEvents(cfg.watchdog_ns, cfg.rejection_events_per_s, self.stats)
        self._last_pose_ned: tuple[float, float, float] | None = None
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
        # the file in progress is fsync'd, and a split recording's pieces closed (summary,
        # fsync, rename), in this thread, never on the caller's (the simulator's lockstep
        # loop, which the ground station re-sends to after 30 ms)
        self._closer = PieceCloser(syncs=self._syncs)
        self._synced_ns = self._clock.now_ns()
        self._summary_key: tuple[int, int] | None = None  # (sink, its bytes) of the size below
        self._summary_bytes = 0
        self._sink: McapSink = self._open_sink()
        if live is not None:
            live.start()

    # -- files -----------------------------------------------------------------------

    @property
    def writing(self) -> Path | None:
        """The side file being written now (renamed to its name when complete)."""
        return None if self._out is None else self._out.temp

    def _file_name(self) -> str:
        if self.config.split_bytes is None and self.config.split_duration_ns is None:
            return str(self.path)
        return str(
            self.path.with_name(
                f"{self.path.stem}_{self._file_index:03d}{self.path.suffix or '.mcap'}"
            )
        )

    def _check_outputs(self) -> None:
        """Refuse now, before any file is touched, what `_open_sink` would refuse later."""
        self._stale: list[Path] = []  # pieces of an earlier series, replaced with force
        self._outputs.check(self._file_name())
        if self.config.split_bytes is None and self.config.split_duration_ns is None:
            return
        # every piece the readers take for one (`log.pieces`: 3 digits or more), so that
        # with force no `_1000` of an earlier, longer series is left behind
        for piece in pieces_of(self.path):
            self._outputs.check(piece)
            self._stale.append(piece)
        if self.path.is_file():
            # the series' own name, an unsplit flight: readers would take it for the series,
            # so it is replaced with it (with force) like an old series' pieces
            self._outputs.check(self.path)
            self._stale.append(self.path)

    def _open_sink(self) -> McapSink:
        """The next file's sink, its metadata and attachments written."""
        name = self._file_name()
        pending = self._outputs.begin(name)
        try:
            sink = self._sink_factory(str(pending.temp))
        except OSError as err:
            pending.discard()
            raise LogError(f"cannot create {name}: {err.strerror or err}") from err
        except BaseException:
            pending.discard()
            raise
        self._out = pending
        if isinstance(sink, McapSink) and sink.path is not None:
            sink.path = name  # its errors name the log, where close() puts what it holds
        self._channels: dict[str, int] = {}
        self._channel_names: dict[int, tuple[str, str]] = {}  # id -> topic, schema (live)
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

    def _maybe_split(self, time_ns: int, batch_raw_bytes: int) -> None:
        """Rotate before a batch of `batch_raw_bytes` (its messages before compression) when
        the piece closed now lands nearer the size asked than closed after it."""
        cfg = self.config
        if self._file_start_ns is None:
            self._file_start_ns = time_ns
        too_big = False
        if cfg.split_bytes is not None:
            sink = self._sink
            ratio = sink.file_bytes_per_raw_byte()  # compression and message indexes
            now = sink.bytes_written + sink.pending_file_bytes()
            after = now + ratio * batch_raw_bytes
            # the summary (schemas repeated, chunk indexes) counts too: near the end only
            if after >= cfg.split_bytes * 0.7:
                # what the summary holds changes with the chunks written (and a new channel,
                # a few bytes): built again only then, not at every batch
                key = (id(sink), sink.bytes_written)
                if self._summary_key != key:
                    self._summary_key, self._summary_bytes = key, sink.summary_size()
                summary = self._summary_bytes
                now, after = now + summary, after + summary
                too_big = now + after >= 2 * cfg.split_bytes  # `now` is the nearer one
        too_old = (
            cfg.split_duration_ns is not None
            and time_ns - self._file_start_ns >= cfg.split_duration_ns
        )
        # a piece holds at least one batch: a size below its own header makes no empty pieces
        if (too_big or too_old) and self._sink.messages_added:
            self._rotate()
            self._file_start_ns = time_ns
        self._maybe_sync()

    def _maybe_sync(self) -> None:
        """Have the closer fsync the file in progress once a chunk age (0.5 s) has passed on
        the recorder's clock: what the sink's own fsync of each chunk would have kept."""
        if not self._closer.syncs or self._out is None:
            return
        now = self._clock.now_ns()
        if now - self._synced_ns >= self._chunk_policy.max_age_ns and self._closer.sync(
            self._out.temp, self._file_name()
        ):
            self._synced_ns = now

    def _rotate(self) -> None:
        """Start the next piece; the one written so far is closed in the closer's thread,
        so the caller (the simulator's lockstep loop) never waits on its summary and fsyncs."""
        self._count_topics()
        old_sink, old_out = self._sink, self._out
        # its last chunk goes to the OS here (no fsync: cheap), so a SIGKILL while it waits
        # for the closer loses no datagram of it, only its summary (`recover` rebuilds it)
        old_sink.flush()
        self._file_index += 1
        try:
            self._sink = self._open_sink()
        except BaseException:
            # no next piece: the last one is closed here, complete, as without a closer
            self._file_index -= 1
            self._closer.wait()
            old_sink.close()
            self._commit_file()
            raise
        self._closer.submit(old_sink, old_out)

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
        cid = self._sink.add_channel(topic, sid, "protobuf", bulk=layout.is_bulk_topic(topic))
        self._channels[topic] = cid
        self._channel_names[cid] = (topic, schema_name)
        return cid

    def _emit(self, topic: str, schema_name: str, time_ns: int, data: bytes) -> None:
        cid = self._channel(topic, schema_name)
        if cid:
            self._sink.add_message(cid, time_ns, data)
            if self.live is not None:
                self.live.offer(LiveBatch(messages=[(topic, schema_name, time_ns, data)]))

    # -- input -----------------------------------------------------------------------

    def record(
        self,
        direction: str | None,
        data: bytes,
        src: Address = NO_ADDRESS,
        dst: Address = NO_ADDRESS,
        time_ns: int | None = None,
        reason: str | None = None,
    ) -> None:
        """Take one datagram as it crossed the wire; `time_ns` its receive time (ns).

        `reason`: why its receiver rejected it (the simulator's `foreign_source`,
        `wrong_channel`, ...); it is then recorded as rejected for that reason and not
        decoded, even when it decodes well."""
        if self.error is not None or self.closed:
            return
        ports = self.config.ports
        if ports and src[1] not in ports and dst[1] not in ports:
            self.stats.skipped += 1
            return
        t = wall_time_ns() if time_ns is None else time_ns
        if not 0 <= t <= MAX_LOG_TIME_NS:
            raise LogError(f"a datagram's time {t} ns is outside what MCAP holds ({_TIME_RANGE})")
        with self._lock:
            pending = self._pending
            pending.append(Pending(direction, bytes(data), src, dst, t, reason))
            self._pending_bytes += len(data)
            if len(pending) == 1:
                self._pending_since = self._clock.now_ns()
            if (
                len(pending) >= self.config.batch_max
                or t - pending[0].time_ns >= self.config.batch_age_ns
                or self._pending_bytes >= self._batch_bytes
                or (self.config.flush_types and claimed_type(data) in self.config.flush_types)
            ):
                self._guarded(self._process)

    # the simulator's tap and socket loops call the recorder by this name too
    __call__ = record

    def log_event(self, time_ns: int, level: int, name: str, message: str) -> None:
        """An event (mode change, watchdog, ...) as foxglove.Log on /events; level 1..5."""
        if self.error is not None or self.closed:
            return
        if not 0 <= time_ns <= MAX_LOG_TIME_NS:
            raise LogError(
                f"event {name!r} at {time_ns} ns is outside what MCAP holds ({_TIME_RANGE})"
            )
        with self._lock:
            self._guarded(self._process)
            self._guarded(lambda: self._event(time_ns, level, name, message))

    def publish(self, topic: str, schema_name: str, time_ns: int, data: bytes) -> None:
        """Write one message of a known schema (`schemas.schema_blob`) that no datagram
        carries, such as the scene geometry of `recorder.scene_geometry`."""
        with self._lock:
            if self.error is None and not self.closed:
                self._guarded(self._process)  # keep the log in time order
                self._guarded(lambda: self._emit(topic, schema_name, time_ns, data))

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
        if time_ns is not None and not self._pending:
            watchdog = self._events.idle(time_ns)
            if watchdog is not None:
                self._guarded(lambda: self._write_event(time_ns, watchdog))
        self._guarded(lambda: self._sink.tick(now))
        self._maybe_sync()

    def _guarded(self, action: Callable[[], None]) -> None:
        try:
            action()
        except LogError as err:
            self.error = err
            self._pending.clear()
            raise

    # -- batch processing ------------------------------------------------------------

    def _process(self) -> None:
        items = self._pending
        if not items:
            return
        self._pending = []
        self._pending_bytes = 0
        self._pending_since = None
        batch = Batch.of(items)
        groups: dict[PacketType | None, list[int]] = {}
        for i, ptype in enumerate(batch.types):
            verdict = items[i].verdict
            if verdict is not None:  # refused by its receiver: kept raw, never decoded
                batch.reasons[i], batch.messages[i] = verdict, _receiver_text(items[i].data)
                continue
            groups.setdefault(ptype, []).append(i)
        for ptype, positions in groups.items():
            if ptype is None or ptype in (PacketType.WAYPOINTS, PacketType.IMAGE):
                self._decode_one_by_one(positions, batch)
            else:
                self._decode_vector(ptype, positions, batch)
        self._write_batch(batch)

    def _decode_one_by_one(self, positions: list[int], batch: Batch) -> None:
        items, decoded = batch.items, batch.decoded
        for i in positions:
            t = items[i].time_ns
            try:
                packet = decode(items[i].data)
            except PacketError as err:
                batch.reasons[i], batch.messages[i] = err.reason, str(err)
                continue
            if not self.config.decoded:
                if isinstance(packet, ImageFragment):
                    self._frames.feed(packet, t, decoded[i], publish=False)
                continue
            if isinstance(packet, Waypoints) and items[i].direction == layout.IN:
                # the ground station's plan (control.publish), beside the simulator's list
                decoded[i].append(
                    Message(
                        layout.TOPIC_STATION_PLAN,
                        "foxglove.PosesInFrame",
                        waypoint_poses_message(packet, t, None),
                    )
                )
            elif isinstance(packet, Waypoints):
                decoded[i].extend(waypoints_messages(packet, t, self._last_pose_ned))
            elif isinstance(packet, ImageFragment):
                header = np.array([packet.raw()], dtype=record_dtype(PacketType.IMAGE))
                decoded[i].append(
                    Message(
                        layout.decoded_topic(PacketType.IMAGE),
                        schemas.packet_message_name(PacketType.IMAGE),
                        schemas.fixed_layout(PacketType.IMAGE).encode(header)[0],
                    )
                )
                self._frames.feed(packet, t, decoded[i], publish=True)

    def _decode_vector(self, ptype: PacketType, positions: list[int], batch: Batch) -> None:
        items, decoded = batch.items, batch.decoded
        size = getattr(PACKET_CLASSES[ptype], "SIZE", None)
        if not any(len(items[i].data) == size for i in positions):
            # nothing to vectorize (and decode_batch wants at least one row of the right size)
            self._decode_one_by_one(positions, batch)
            return
        result = decode_batch(ptype, [items[i].data for i in positions])
        good = set(result.index.tolist())
        if len(good) != len(positions):
            for k, i in enumerate(positions):
                if k in good:
                    continue
                try:
                    decode(items[i].data)
                    reason, text = "bad_size", "rejected by the batch decoder"
                    batch.reasons[i], batch.messages[i] = reason, text
                except PacketError as err:
                    batch.reasons[i], batch.messages[i] = err.reason, str(err)
        if len(result.records) == 0:
            return
        rec = result.records
        where = [positions[k] for k in result.index.tolist()]
        times = [items[i].time_ns for i in where]
        events = self._events
        if ptype in VEHICLE_COMMANDS:
            for t, watchdog in events.commands(times):
                self._write_event(t, watchdog)
        if ptype in (PacketType.JOYSTICK, PacketType.WRENCH):
            pressed = events.buttons(ptype, rec["buttons"].tolist(), times)
            for i, event in zip(where, pressed, strict=True):
                if event is not None:
                    decoded[i].append(event)
        elif ptype == PacketType.SIMCTL:
            for k, i in enumerate(where):
                decoded[i].append(
                    events.simctl(times[k], int(rec["command"][k]), int(rec["arg"][k]))
                )
        if not self.config.decoded:
            return
        topic = layout.decoded_topic(ptype)
        schema = schemas.packet_message_name(ptype)
        for i, payload in zip(where, schemas.fixed_layout(ptype).encode(rec), strict=True):
            decoded[i].append(Message(topic, schema, payload))
        if ptype == PacketType.POSE:
            self._last_pose_ned = (
                float(rec["x_m"][-1]),
                float(rec["y_m"][-1]),
                float(rec["z_m"][-1]),
            )
            for i, extra in zip(where, vehicle_pose_messages(times, rec), strict=True):
                decoded[i].extend(extra)
        elif ptype == PacketType.MSTATE:
            offset = self.config.manipulator_offset_flu_m
            for i, extra in zip(where, ee_pose_messages(times, rec, offset), strict=True):
                decoded[i].extend(extra)

    def _write_event(self, time_ns: int, event: Message) -> None:
        self._emit(event.topic, event.schema, time_ns, event.data)

    def _event(self, time_ns: int, level: int, name: str, text: str) -> None:
        self._write_event(time_ns, self._events.message(time_ns, level, name, text))

    def _write_batch(self, batch: Batch) -> None:
        items, types, reasons, decoded = batch.items, batch.types, batch.reasons, batch.decoded
        stats = self.stats
        if stats.first_ns is None:
            stats.first_ns = items[0].time_ns
        split = self.config.split_bytes is not None
        self._closer.check()  # a piece that failed to close (a full disk) stops the recording
        self._maybe_split(items[0].time_ns, self._raw_size(batch) if split else 0)
        channels = self._channels
        out: list[tuple[int, int, bytes]] = []
        add = out.append
        flows = self._flows
        raw_datagram = wire_pb.raw_datagram
        valid = wire_pb.VALID_TRUE
        size = 0
        for i, (direction, data, src, dst, t, _verdict) in enumerate(items):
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
                text = f"{type_name} {direction_name} from {src[0]}:{src[1]}: {batch.messages[i]}"
                event = self._events.rejection(t, reason, text)
                if event is not None:
                    decoded[i].append(event)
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
        last = max(item.time_ns for item in items)
        if stats.last_ns is None or last > stats.last_ns:
            stats.last_ns = last
        stats.bytes_in += size
        stats.datagrams += len(items)
        if self.live is not None:
            self._offer_live(out, batch)

    @staticmethod
    def _raw_size(batch: Batch) -> int:
        """About what `batch` adds to the chunks before compression: its datagrams and decoded
        messages, each with its record header and a RawDatagram's route and times."""
        n = len(batch.items) + sum(len(d) for d in batch.decoded)
        payload = sum(len(item.data) for item in batch.items)
        payload += sum(len(m.data) for d in batch.decoded for m in d)
        return payload + n * MESSAGE_RECORD_BYTES + len(batch.items) * RAW_DATAGRAM_EXTRA_BYTES

    def _offer_live(self, out: list[tuple[int, int, bytes]], batch: Batch) -> None:
        assert self.live is not None
        names = self._channel_names
        live = LiveBatch(
            # camera frames go live thinned and as JPEG (the batch's frames), not as recorded
            messages=[
                (*names[cid], t, payload)
                for cid, t, payload in out
                if not names[cid][0].startswith(CAMERA_PREFIX)
            ],
            datagrams=[
                (ptype, item.time_ns, item.data)
                for item, ptype, reason in zip(batch.items, batch.types, batch.reasons, strict=True)
                if ptype is not None and reason is None
            ],
            frames=self._frames.take_live(),
        )
        self.live.offer(live)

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

    def close(self, complete: bool = True) -> RecordStats:
        """Process what is pending, write the summary and close the file(s).

        `complete` False (the run was interrupted, or failed): the file in progress is
        closed as readable as it is, but stays at its side name (`NAME.partial.mcap`,
        `stats.partial`), so it never replaces a complete file; pieces already closed stay."""
        with self._lock:
            return self._close(complete)

    def _close(self, complete: bool = True) -> RecordStats:
        if self.closed:
            return self.stats
        # every piece handed to the closer is closed (or failed) before the last one is
        closer_error = self._closer_failure()
        try:
            if self.error is None and closer_error is None:
                self._guarded(self._process)
                # the batches still waiting may have rotated: that piece too is closed
                # before the last one (the process may exit right after this close)
                closer_error = self._closer_failure()
                self._close_live()
                self._count_topics()
                self._sink.close()
            else:
                self._close_live()
                self._sink.abandon()
            if complete and self.error is None and closer_error is None:
                self._commit_file()
                # with force the new series replaces the old: no old piece past its end
                for piece in self._stale:
                    if str(piece) not in self.stats.files:
                        piece.unlink(missing_ok=True)
            elif self._out is not None:
                # a cut flight is no replacement for the file at its name: it stays beside
                # it, where `recover` and the readers find it
                out, self._out = self._out, None
                self.stats.partial = str(out.temp)
                if self.stats.files:
                    self.stats.files[-1] = str(out.temp)
        finally:
            self.closed = True
        a = self._frames.assembler
        self.stats.frames_incomplete = a.incomplete
        self.stats.frames_dropped_by_reason = dict(sorted(a.frames_dropped_by_reason.items()))
        self.stats.fragments_rejected = dict(sorted(a.rejected_by_reason.items()))
        if closer_error is not None:
            raise closer_error
        return self.stats

    def _closer_failure(self) -> AirobotsError | None:
        """Wait for every piece handed to the closer; its first failure, unless it was
        raised to the caller already."""
        try:
            self._closer.wait()
        except AirobotsError as err:
            if err is not self.error:  # not yet raised to the caller: raised by this close
                if isinstance(err, LogError):
                    self.error = err
                return err
        return None

    def _close_live(self) -> None:
        """Stop the live views; their drop counts go into the stats and the log's metadata."""
        if self.live is None:
            return
        self.live.close()
        self.stats.live_dropped = self.live.dropped()
        self.stats.live_errors = self.live.errors()
        if self.error is None and not self._sink.closed:
            meta = {
                f"dropped.{sink}.{topic}": str(n)
                for sink, counts in self.stats.live_dropped.items()
                for topic, n in counts.items()
            }
            meta.update({f"error.{sink}": text for sink, text in self.stats.live_errors.items()})
            meta["sinks"] = ",".join(self.stats.live_dropped)
            self._sink.add_metadata(LIVE_METADATA_NAME, meta)

    def _commit_file(self) -> None:
        if self._out is not None:
            out, self._out = self._out, None
            out.commit()

    def discard(self) -> None:
        """Close without keeping anything: the job could not start (a port in use, ...).
        Files already complete (split pieces) stay; the one in progress is removed and
        whatever was at its name is left as it was."""
        with self._lock:
            if self.closed:
                return
            self.closed = True
            self._pending.clear()
            if self.live is not None:
                self.live.close()
            try:
                with contextlib.suppress(AirobotsError):  # the pieces closed stay as they are
                    self._closer.wait()
                self._sink.abandon()
            finally:
                if self._out is not None:
                    self._out.discard()
                    self._out = None
                    self.stats.files.pop()

    def __enter__(self) -> FlightRecorder:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, *exc: object) -> None:
        # an exception (Ctrl-C, a failed flight) cut the recording short: keep it partial
        self.close(complete=exc_type is None)
