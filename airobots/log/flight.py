"""One flight log read into arrays, in a single pass over the MCAP file.

The recorder's chunks mix every channel, so each read of a topic decompresses
the whole file; replaying a long flight with stereo frames therefore reads
everything once: raw datagrams (decoded in bulk by `decode_batch`, a chunk at a
time, so the flight is held as numpy records and never as datagrams), the
assembled camera images, the events, and the attachments.

Two clocks per sample: `time_ns`, the MCAP log time (receive time), and
`sim_ns`, the packet's own Timestamp unwrapped and anchored to POSE (the
flight's clock; in a simulated flight, simulation time), by the one time
base of `airobots.log.timebase`.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np
import numpy.typing as npt
from google.protobuf.message import DecodeError

from airobots.codecs import PacketType, Waypoints, decode, decode_batch, record_dtype
from airobots.codecs.batch import decode_rows
from airobots.codecs.dispatch import PACKET_CLASSES
from airobots.codecs.facts import PACKET_FACTS
from airobots.codecs.packets import FixedPacket
from airobots.errors import AirobotsError, LogError, PacketError, ViewerError
from airobots.log import layout, schemas
from airobots.log.attachments import Attachment, by_role, toml_table
from airobots.log.mcap_scan import Payloads, proto_fields
from airobots.log.reader import Event, FlightLog, open_log
from airobots.log.resent import fresh_mask
from airobots.log.timebase import Anchor, ImageClock, anchor_of, channel_sim_ns, unwrap_ticks
from airobots.models.vehicle import VehicleParams, load_vehicle

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]

# packet types decoded in bulk (IMAGE comes from the assembled camera topics)
BULK_TYPES = tuple(
    p for p in PacketType if p not in (PacketType.IMAGE, PacketType.WAYPOINTS, PacketType.SIMCTL)
)
_IMAGE_SCHEMAS = ("foxglove.RawImage", "foxglove.CompressedImage")
# datagrams of one channel decoded per decode_batch call: few numpy calls, bounded memory
DECODE_BATCH = 16384


@dataclass(frozen=True)
class Channel:
    """All valid packets of one type and direction, in log-time order."""

    ptype: PacketType
    time_ns: IntArray  # log (receive) time
    sim_ns: IntArray  # the packet's Timestamp, unwrapped, in ns
    records: np.ndarray  # structured, airobots.codecs.record_dtype(ptype)

    def __len__(self) -> int:
        return len(self.time_ns)

    def fresh(self) -> Channel:
        """Without the re-sent packets (`airobots.log.resent`): the sender's samples."""
        keep = fresh_mask(self.sim_ns)
        if keep.all():
            return self
        return Channel(self.ptype, self.time_ns[keep], self.sim_ns[keep], self.records[keep])


@dataclass(frozen=True)
class Images:
    """The frames of one camera: raw RGBA8 or compressed (PNG/JPEG) bytes."""

    camera: str
    time_ns: IntArray
    sim_ns: IntArray  # the frame's IMAGE Timestamp (airobots.log.timebase.ImageClock)
    width: int
    height: int
    encoding: str  # 'rgba8', 'png' or 'jpeg'
    data: list[bytes]  # empty when the frames went to an image sink

    def __len__(self) -> int:
        return len(self.time_ns)


@dataclass(frozen=True)
class WaypointList:
    """The released waypoints as last sent (NED, m, rad, s) and when."""

    time_ns: int
    ids: tuple[int, ...]
    pos_ned_m: FloatArray  # (K, 3)
    yaw_rad: FloatArray
    hold_s: FloatArray
    # OUT: the simulator's released waypoints; IN: the ground station's plan (control.publish)
    direction: str = layout.OUT


@dataclass(frozen=True)
class Flight:
    """A flight log's contents as arrays; `channels` keyed by (type, direction)."""

    path: Path
    start_ns: int
    end_ns: int
    channels: dict[tuple[PacketType, str], Channel]
    images: dict[str, Images]
    events: list[Event]
    waypoint_lists: list[WaypointList]
    attachments: dict[str, bytes]
    metadata: dict[str, dict[str, str]]
    topic_counts: dict[str, int] = field(default_factory=dict)

    def channel(self, ptype: PacketType, direction: str | None = None) -> Channel | None:
        """The packets of one type (nominal direction unless given), None if absent."""
        d = direction or layout.NOMINAL_DIRECTION[ptype]
        return self.channels.get((ptype, d))

    @property
    def duration_s(self) -> float:
        """From the first to the last message kept, in s."""
        return (self.end_ns - self.start_ns) / 1e9

    @property
    def sim_duration_s(self) -> float:
        """Simulated (or the vehicle's own) flight time, first to last POSE, in s; the log's
        duration without POSE samples."""
        a = self.anchor
        return (a.end_ns - a.start_ns) / 1e9 if a is not None else self.duration_s

    @property
    def anchor(self) -> Anchor | None:
        """The flight's clock (its POSE samples' log and sim times), None without POSE."""
        pose = self.channel(PacketType.POSE)
        return anchor_of(pose.time_ns, pose.sim_ns) if pose is not None else None

    @property
    def first_pose_sim_ns(self) -> int:
        """Sim time of the first POSE, the origin of plan times; 0 without POSE samples."""
        pose = self.channel(PacketType.POSE)
        return int(pose.sim_ns[0]) if pose is not None and len(pose) else 0

    def attachment_of(self, role: str) -> Attachment | None:
        """The first attachment of a role ('vehicle', 'scene', 'mission', 'gains'), by the one
        rule of `airobots.log.attachments`; None if the log carries none."""
        return by_role(Attachment(n, "", d, 0) for n, d in self.attachments.items()).get(role)

    def attached_table(self, role: str) -> dict[str, Any] | None:
        """The attachment of a role parsed as TOML, None if the log carries none."""
        att = self.attachment_of(role)
        return None if att is None else toml_table(att)

    def vehicle(self) -> VehicleParams:
        """The vehicle file attached to the log, else the default."""
        table = self.attached_table("vehicle")
        if table is not None:
            try:
                return load_vehicle(None, table)
            except AirobotsError:
                pass
        return load_vehicle(None)


ImageSink = Callable[["LoggedImage"], None]


@dataclass(frozen=True)
class LoggedImage:
    """One camera image as the log holds it, with both clocks (ns)."""

    camera: str
    time_ns: int
    sim_ns: int
    width: int  # 0 for compressed images
    height: int
    encoding: str  # 'rgba8', 'png' or 'jpeg'
    data: bytes | memoryview


_RAW_CLASS: Any = None


def _read_order(topic: str, pose_topics: set[str], kinds: dict[str, tuple[str, str]]) -> int:
    if topic in pose_topics:
        return 0
    return 1 if kinds.get(topic, ("", ""))[1] == "fragment" else 2


def _pose_clock(clock: ImageClock, time_ns: int, datagram: bytes) -> None:
    """Tell the image clock of a POSE datagram (its Timestamp is the uint32 at bytes 32..36)."""
    if len(datagram) == 40:
        clock.pose(time_ns, int.from_bytes(datagram[32:36], "little"))


def _raw_head(payload: memoryview) -> memoryview:
    """The first bytes of a serialized airobots.RawDatagram's `data` (field 1, written
    first): enough for an IMAGE fragment's header, without copying its pixels."""
    if len(payload) < 2 or payload[0] != 0x0A:
        return memoryview(b"")
    n, shift, i = 0, 0, 1
    while i < len(payload) and i < 6:
        b = payload[i]
        n |= (b & 0x7F) << shift
        shift += 7
        i += 1
        if b < 0x80:
            return payload[i : i + n]
    return memoryview(b"")


def _raw_data(payload: memoryview) -> bytes:
    """The datagram of a serialized airobots.RawDatagram. The recorder writes `data`
    (field 1) first, so it is sliced out; other layouts get a full parse. Validity needs
    no reading: decode_batch rejects what the recorder marked invalid by the same rules."""
    if len(payload) > 2 and payload[0] == 0x0A and payload[1] < 0x80:
        return bytes(payload[2 : 2 + payload[1]])
    global _RAW_CLASS
    if _RAW_CLASS is None:
        _RAW_CLASS = schemas.message_class(schemas.RAW_DATAGRAM)
    msg = _RAW_CLASS()
    msg.ParseFromString(payload)
    return bytes(msg.data)


# datagrams of a channel in a chunk that pay for numpy passes (~8 calls) over `_raw_data`
# (~1 us each): a stereo chunk brings ~10 a channel, a telemetry-only one ~40
FIXED_ROWS_MIN = 24


def _fixed_rows(payloads: Sequence[memoryview], ptype: PacketType | None) -> np.ndarray | None:
    """The datagrams of one channel's serialized airobots.RawDatagrams in a chunk as an
    (N, size) uint8 array, in numpy passes (no Python object a message), when the type is
    of fixed size and every payload holds `data` first with that many bytes, as the
    recorder writes it: the bytes `_raw_data` would slice out. None otherwise."""
    if not isinstance(payloads, Payloads) or ptype not in BULK_TYPES:
        return None
    if len(payloads) < FIXED_ROWS_MIN:
        return None
    cls = PACKET_CLASSES[ptype]
    if not issubclass(cls, FixedPacket) or cls.SIZE >= 0x80:
        return None
    view, starts, ends = payloads.bounds()
    data = np.frombuffer(view, dtype=np.uint8)
    size = cls.SIZE
    if not (
        bool((ends - starts >= 2 + size).all())
        and bool((data[starts] == 0x0A).all())
        and bool((data[starts + 1] == size).all())
    ):
        return None
    return data[(starts + 2)[:, None] + np.arange(size)]


LogSource = str | os.PathLike[str] | Sequence[str | os.PathLike[str]] | FlightLog


def _opened(path: LogSource, warn: bool) -> contextlib.AbstractContextManager[FlightLog]:
    """An open log as a context: `path` itself, left open, when it is one already (a
    reader that loads a long flight window by window parses its summary once)."""
    if isinstance(path, FlightLog):
        return contextlib.nullcontext(path)
    return open_log(path) if warn else open_log(path, warn=None)


def load_flight(
    path: LogSource,
    start_s: float | None = None,
    end_s: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    image_sink: ImageSink | None = None,
    images: bool = True,
    types: Iterable[PacketType] | None = None,
    warn_incomplete: bool = True,
) -> Flight:
    """Read a flight log (MCAP) into arrays; `start_s`/`end_s` crop it (s from the log start).

    `types` (default: all) are the packet types whose channels are decoded; a command that
    needs a few (compare: POSE and MSTATE) holds only those, a few dozen bytes a period.
    WAYPOINTS lists and events are always read. `warn_incomplete` false: no warning line
    for a file without summary (a caller reading it in windows warns once).

    `progress(n, total)` is called after each MCAP chunk with n = 1 and the log's chunk
    count. With `image_sink`, camera frames go to it as they are read
    (so that a long flight's images never sit in memory) and `Flight.images` keeps
    only their times; with `images` false they are not read at all. `path` may be a
    log opened already (it stays open).
    """
    with _opened(path, warn_incomplete) as log:
        try:
            wanted = None if types is None else {t.name for t in types} | {"WAYPOINTS"}
            return _load(log, start_s, end_s, progress, image_sink, images, wanted)[0]
        except DecodeError as err:  # a payload of a chunk that decompressed but is damaged
            raise LogError(
                f"{path}: a message does not parse, the file is damaged ({err}); "
                "`airobots recover` saves what comes before the damage"
            ) from err


def camera_names(path: LogSource) -> list[str]:
    """The cameras whose images a log holds, sorted."""
    with _opened(path, False) as log:
        channels = log.channels.values()
        return sorted(
            {
                c.topic.split("/")[2]
                for c in channels
                if c.topic.startswith("/camera/") and c.schema_name in _IMAGE_SCHEMAS
            }
        )


def _load(
    log: FlightLog,
    start_s: float | None,
    end_s: float | None,
    progress: Callable[[int, int], None] | None,
    image_sink: ImageSink | None,
    images: bool,
    wanted: set[str] | None = None,
    check_crc: bool = True,
    span_ns: tuple[int, int] | None = None,
) -> tuple[Flight, int | None]:
    """The flight between `start_s` and `end_s` (or the log times `span_ns`), and the log
    time of its last message read (None without any)."""
    start = log.start_ns + round(start_s * 1e9) if start_s is not None else None
    end = log.start_ns + round(end_s * 1e9) if end_s is not None else None
    if span_ns is not None:
        start, end = span_ns
    if start is not None and end is not None and end < start:
        raise ViewerError(f"--end ({end_s} s) is before --start ({start_s} s)")
    # one pass over the chunks: raw datagrams (IMAGE aside), assembled images, events
    routes: dict[str, tuple[str, str]] = {}
    kinds: dict[str, tuple[str, str]] = {}
    for ch in log.channels.values():
        topic, schema = ch.topic, ch.schema_name
        parsed = layout.parse_raw_topic(topic)
        if parsed is not None and parsed[1] != PacketType.IMAGE.name:
            if wanted is None or parsed[1] in wanted:
                routes[topic] = (parsed[1], parsed[0])
        elif topic == layout.TOPIC_EVENTS:
            kinds[topic] = ("", "event")
        elif images and topic.startswith("/camera/") and schema in _IMAGE_SCHEMAS:
            kinds[topic] = (topic.split("/")[2], schema)
    # decoded a chunk at a time: the flight is held as numpy records, never as datagrams
    by_route = {r: _Route(r) for r in routes.values()}
    if images:  # the fragments' headers give each frame its IMAGE Timestamp
        for ch in log.channels.values():
            if layout.parse_raw_topic(ch.topic) == (layout.OUT, PacketType.IMAGE.name):
                kinds[ch.topic] = ("", "fragment")
    pose_topics = {t for t, r in routes.items() if r == (PacketType.POSE.name, layout.OUT)}
    clock = ImageClock(layout.camera_name)  # the name in its topic, /camera/<name>/image
    frames: dict[str, dict[str, Any]] = {}
    events: list[Event] = []
    last: int | None = None
    n_chunks = log.chunk_count
    for chunk in log.chunks(set(routes) | set(kinds), start, end, check_crc):
        # POSE, then IMAGE fragments: the frames of this chunk take their times from them
        for topic in sorted(chunk, key=lambda t: _read_order(t, pose_topics, kinds)):
            times, payloads = chunk[topic].times, chunk[topic].payloads
            last = times[-1] if last is None else max(last, times[-1])
            route = routes.get(topic)
            if route is not None:
                target = by_route[route]
                rows = _fixed_rows(payloads, target.ptype)
                if rows is not None:
                    target.add_rows(times, rows)
                    last_datagram = rows[-1].tobytes()
                else:
                    data = [_raw_data(p) for p in payloads]
                    target.add(times, data)
                    last_datagram = data[-1]
                if topic in pose_topics:
                    _pose_clock(clock, times[-1], last_datagram)
                continue
            camera, schema = kinds[topic]
            if schema == "fragment":
                for t, p in zip(times, payloads, strict=True):
                    clock.fragment(t, _raw_head(p))
                continue
            if schema == "event":
                for t, p in zip(times, payloads, strict=True):
                    msg: Any = schemas.decode_message("foxglove.Log", bytes(p))
                    events.append(Event(t, int(msg.level), msg.name, msg.message))
                continue
            for t, p in zip(times, payloads, strict=True):
                frame = _frame(camera, t, clock.sim_of(camera, t), schema, p)
                _add_frame(frames, frame, image_sink)
        if progress is not None:
            progress(1, n_chunks)
    channels, waypoint_lists = _decode_routes(by_route)
    kept = {
        name: Images(
            name,
            np.asarray(f["t"], dtype=np.int64),
            np.asarray(f["sim"], dtype=np.int64),
            f["w"],
            f["h"],
            f["enc"],
            f["data"],
        )
        for name, f in frames.items()
    }
    counts = {topic: ch.message_count for topic, ch in log.channels.items()}
    flight = Flight(
        path=log.path,
        start_ns=start if start is not None else log.start_ns,
        end_ns=end if end is not None else (last if last is not None else log.end_ns),
        channels=channels,
        images=kept,
        events=events,
        waypoint_lists=waypoint_lists,
        attachments={name: a.data for name, a in log.attachments.items()},
        metadata=dict(log.metadata),
        topic_counts=counts,
    )
    return flight, last


def _frame(camera: str, t: int, sim: int, schema: str, payload: memoryview) -> LoggedImage:
    """A foxglove.RawImage (width 2, height 3, encoding 4, data 6) or CompressedImage
    (data 2, format 3) as a LoggedImage; the pixels stay a view into the chunk until batched."""
    f = proto_fields(payload)

    def text(n: int) -> str:
        v = f.get(n, b"")
        return bytes(v).decode() if isinstance(v, memoryview) else ""

    def blob(n: int) -> memoryview:
        v = f.get(n)
        return v if isinstance(v, memoryview) else memoryview(b"")

    if schema == "foxglove.RawImage":
        w, h = f.get(2, 0), f.get(3, 0)
        return LoggedImage(
            camera,
            t,
            sim,
            int(w) if isinstance(w, int) else 0,
            int(h) if isinstance(h, int) else 0,
            text(4),
            blob(6),
        )
    return LoggedImage(camera, t, sim, 0, 0, text(3), blob(2))


def _add_frame(
    frames: dict[str, dict[str, Any]], frame: LoggedImage, sink: ImageSink | None
) -> None:
    """Keep a frame (its times only when a sink takes the pixels)."""
    f = frames.setdefault(
        frame.camera,
        {
            "t": [],
            "sim": [],
            "data": [],
            "w": frame.width,
            "h": frame.height,
            "enc": frame.encoding,
        },
    )
    if (frame.width, frame.height, frame.encoding) != (f["w"], f["h"], f["enc"]):
        return  # one camera changing size mid-flight: keep the first format
    f["t"].append(frame.time_ns)
    f["sim"].append(frame.sim_ns)
    if sink is not None:
        sink(frame)
    else:
        f["data"].append(bytes(frame.data))


class _Route:
    """One (packet type, direction) while the chunks stream past: each chunk's datagrams
    decoded in bulk at once (columnar batches), the waypoint lists as they change."""

    def __init__(self, route: tuple[str, str]) -> None:
        type_name, self.direction = route
        known = type_name in PacketType.__members__
        self.ptype = PacketType[type_name] if known else None
        self.times: list[IntArray] = []
        self.records: list[np.ndarray] = []
        self.waypoint_lists: list[WaypointList] = []
        self._last_list: tuple[Any, ...] | None = None
        self._pending_t: list[int] = []
        self._pending: list[bytes | np.ndarray] = []  # datagrams, or (N, size) arrays of them
        self._pending_n = 0
        self._rows = False  # whether some of _pending are arrays

    def add(self, times: list[int], data: list[bytes]) -> None:
        if self.ptype == PacketType.WAYPOINTS:
            lists, self._last_list = _waypoint_lists(times, data, self._last_list, self.direction)
            self.waypoint_lists.extend(lists)
        elif self.ptype in BULK_TYPES:
            self._pending_t.extend(times)
            self._pending.extend(data)
            self._pending_n += len(data)
            if self._pending_n >= DECODE_BATCH:
                self.flush()

    def add_rows(self, times: list[int], rows: np.ndarray) -> None:
        """Datagrams of this fixed-size type as an (N, size) uint8 array (`_fixed_rows`)."""
        self._pending_t.extend(times)
        self._pending.append(rows)
        self._pending_n += len(rows)
        self._rows = True
        if self._pending_n >= DECODE_BATCH:
            self.flush()

    def flush(self) -> None:
        """Decode what is pending (one decode_batch call for many chunks' datagrams)."""
        if not self._pending or self.ptype is None:
            return
        pending = self._pending
        if not self._rows:
            batch = decode_batch(self.ptype, cast(list[bytes], pending))
        elif all(isinstance(p, np.ndarray) for p in pending):
            # datagrams of the right size: decode_batch's own rows (rejects named from them)
            batch = decode_rows(self.ptype, np.concatenate(pending))
        else:
            batch = decode_batch(self.ptype, _datagrams(pending))
        self.times.append(np.asarray(self._pending_t, dtype=np.int64)[batch.index])
        self.records.append(batch.records)
        self._pending_t, self._pending, self._pending_n, self._rows = [], [], 0, False


def _datagrams(pending: list[bytes | np.ndarray]) -> list[bytes]:
    """Pending datagrams and arrays of them as one list of datagrams, in order."""
    out: list[bytes] = []
    for p in pending:
        if isinstance(p, np.ndarray):
            out.extend(row.tobytes() for row in p)
        else:
            out.append(p)
    return out


def _decode_routes(
    by_route: dict[tuple[str, str], _Route],
) -> tuple[dict[tuple[PacketType, str], Channel], list[WaypointList]]:
    channels: dict[tuple[PacketType, str], Channel] = {}
    waypoint_lists: list[WaypointList] = []
    for r in by_route.values():
        r.flush()
        waypoint_lists.extend(r.waypoint_lists)
        if r.ptype is None or r.ptype not in BULK_TYPES:
            continue
        ptype = r.ptype
        if r.times:
            t = np.concatenate(r.times)
            records = np.concatenate(r.records)
        else:
            t, records = np.zeros(0, np.int64), decode_batch(ptype, []).records
        r.times, r.records = [], []
        if len(t) > 1 and not bool(np.all(t[1:] >= t[:-1])):  # sorted: no copy of a flight
            order = np.argsort(t, kind="stable")
            t, records = t[order], records[order]
        bits = PACKET_FACTS[ptype].width
        sim = unwrap_ticks(records["timestamp"], bits) if len(records) else np.empty(0, np.int64)
        channels[(ptype, r.direction)] = Channel(ptype, t, sim, records)
    waypoint_lists.sort(key=lambda w: w.time_ns)
    return _on_clock(channels), waypoint_lists


def _on_clock(
    channels: dict[tuple[PacketType, str], Channel],
) -> dict[tuple[PacketType, str], Channel]:
    """Every channel on the flight's clock: anchored to POSE at each sample's moment."""
    ref = channels.get((PacketType.POSE, layout.OUT))
    anchor = anchor_of(ref.time_ns, ref.sim_ns) if ref is not None else None
    for key, ch in list(channels.items()):
        if ch is ref:
            continue
        bits = PACKET_FACTS[ch.ptype].width
        sim = channel_sim_ns(ch.records["timestamp"], bits, ch.time_ns, anchor)
        channels[key] = Channel(ch.ptype, ch.time_ns, sim, ch.records)
    return channels


def joined(
    parts: Sequence[Flight], types: Iterable[PacketType], start_ns: int, end_ns: int | None
) -> Flight:
    """The consecutive windows `parts` of one log (`load_flight` with --start/--end) as one
    Flight holding only the channels of `types` (their sim times unwrapped over the whole),
    the events and the waypoint lists; `end_ns` None: the last of these. A reader that
    streams a flight window by window keeps its overview this way, in the same pass."""
    keep = set(types)
    by_key: dict[tuple[PacketType, str], list[Channel]] = {}
    events: list[Event] = []
    lists: list[WaypointList] = []
    for part in parts:
        for key, ch in part.channels.items():
            if key[0] in keep:
                by_key.setdefault(key, []).append(ch)
        events.extend(part.events)
        for w in part.waypoint_lists:  # each window starts its own list: the same one again
            if not lists or not _same_list(lists[-1], w):
                lists.append(w)
    channels: dict[tuple[PacketType, str], Channel] = {}
    for (ptype, direction), chs in by_key.items():
        t = np.concatenate([c.time_ns for c in chs])
        records = np.concatenate([c.records for c in chs])
        bits = PACKET_FACTS[ptype].width
        sim = unwrap_ticks(records["timestamp"], bits) if len(records) else np.empty(0, np.int64)
        channels[(ptype, direction)] = Channel(ptype, t, sim, records)
    if end_ns is None:
        ends = [int(c.time_ns[-1]) for c in channels.values() if len(c)]
        ends += [e.time_ns for e in events[-1:]] + [w.time_ns for w in lists[-1:]]
        end_ns = max(ends, default=parts[-1].end_ns if parts else start_ns)
    first = parts[0] if parts else None
    return Flight(
        path=first.path if first is not None else Path(),
        start_ns=start_ns,
        end_ns=end_ns,
        channels=_on_clock(channels),
        images={},
        events=events,
        waypoint_lists=lists,
        attachments=dict(first.attachments) if first is not None else {},
        metadata=dict(first.metadata) if first is not None else {},
        topic_counts=dict(first.topic_counts) if first is not None else {},
    )


def _same_list(a: WaypointList, b: WaypointList) -> bool:
    return (
        a.ids == b.ids
        and np.array_equal(a.pos_ned_m, b.pos_ned_m)
        and np.array_equal(a.yaw_rad, b.yaw_rad)
        and np.array_equal(a.hold_s, b.hold_s)
    )


def _waypoint_lists(
    times: list[int], data: list[bytes], previous: tuple[Any, ...] | None, direction: str
) -> tuple[list[WaypointList], tuple[Any, ...] | None]:
    """The lists that differ from the one before (`previous`, carried across chunks)."""
    out = []
    for t, d in zip(times, data, strict=True):
        try:
            packet = decode(d)
        except PacketError:
            continue
        if not isinstance(packet, Waypoints):
            continue
        key = tuple((w.id, w.x_m, w.y_m, w.z_m, w.yaw_rad, w.hold_s) for w in packet.waypoints)
        if key == previous:  # re-sent every 2 s unchanged
            continue
        previous = key
        wps = packet.waypoints
        out.append(
            WaypointList(
                t,
                tuple(w.id for w in wps),
                np.array([[w.x_m, w.y_m, w.z_m] for w in wps], dtype=np.float64).reshape(-1, 3),
                np.array([w.yaw_rad for w in wps], dtype=np.float64),
                np.array([w.hold_s for w in wps], dtype=np.float64),
                direction,
            )
        )
    return out, previous


# what an overview keeps of each packet (besides its two times): the fields that the
# review's layout, the plan, its errors and the compare report read
OVERVIEW_TYPES = (PacketType.POSE, PacketType.MSTATE, PacketType.REFERENCE)
OVERVIEW_FIELDS: dict[PacketType, tuple[str, ...] | None] = {
    PacketType.POSE: ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad"),
    PacketType.MSTATE: ("fx_n", "fy_n", "fz_n"),
    PacketType.REFERENCE: None,  # the ground station's plan: all of it
}
OVERVIEW_WINDOW_S = 60.0  # log time decoded at once while the overview is gathered


class _Compact:
    """One channel gathered window by window into arrays sized once from the summary's
    count (no list of batches, no concatenation of the flight): log times and the fields
    kept with the Timestamp, as decode_batch gave them."""

    def __init__(
        self, ptype: PacketType, capacity: int, fields: tuple[str, ...] | None = None
    ) -> None:
        full = record_dtype(ptype)
        names = (
            fields if fields is not None else tuple(n for n in full.names or () if n != "timestamp")
        )
        self.ptype = ptype
        self.dtype = np.dtype([(n, full[n]) for n in (*names, "timestamp")])
        self.time = np.empty(capacity, np.int64)
        self.records = np.empty(capacity, self.dtype)
        self.n = 0

    def add(self, ch: Channel) -> None:
        n, m = self.n, len(ch)
        if n + m > len(self.time):  # more than the summary counted: grow
            size = max(2 * len(self.time), n + m)
            self.time = np.resize(self.time, size)
            self.records = np.resize(self.records, size)
        self.time[n : n + m] = ch.time_ns
        for name in self.dtype.names or ():
            self.records[name][n : n + m] = ch.records[name]
        self.n = n + m

    def channel(self) -> Channel:
        """The gathered packets, their Timestamps unwrapped over the whole."""
        n = self.n
        t, records = self.time[:n], self.records[:n]
        if n > 1 and not bool(np.all(t[1:] >= t[:-1])):
            order = np.argsort(t, kind="stable")
            t, records = t[order], records[order]
        bits = PACKET_FACTS[self.ptype].width
        return Channel(self.ptype, t, unwrap_ticks(records["timestamp"], bits), records)


def opened(path: LogSource) -> contextlib.AbstractContextManager[FlightLog]:
    """An open log as a context (its summary parsed once for several passes): `path`
    itself, left open, when it is one already; a file without summary warned about."""
    return _opened(path, True)


def overview_windows(
    log: FlightLog,
    types: Iterable[PacketType],
    start_ns: int,
    limit_ns: int,
    window_s: float = OVERVIEW_WINDOW_S,
    check_crc: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> Iterator[tuple[Flight, int | None]]:
    """The flight between the log times `start_ns` and `limit_ns` (excluded) window by
    window of `window_s`, each with the channels of `types` (on that window's clock),
    the events and the waypoint lists, and the log time of its last message (None
    without any); at least one window, in log-time order. A damaged payload raises
    protobuf's DecodeError (`load_overview` words it)."""
    wanted = {t.name for t in types} | {"WAYPOINTS"}
    window = max(1, round(window_s * 1e9))
    t0 = start_ns
    first = True
    while first or t0 < limit_ns:
        first = False
        t1 = min(t0 + window, limit_ns) if t0 < limit_ns else t0
        yield _load(log, None, None, progress, None, False, wanted, check_crc, (t0, t1))
        t0 = t1
        if t1 >= limit_ns:
            break


def load_overview(
    path: LogSource,
    start_s: float | None = None,
    end_s: float | None = None,
    window_s: float = OVERVIEW_WINDOW_S,
    check_crc: bool = True,
    progress: Callable[[int, int], None] | None = None,
    types: Sequence[PacketType] = OVERVIEW_TYPES,
    fields: Mapping[PacketType, tuple[str, ...] | None] = OVERVIEW_FIELDS,
    on_window: Callable[[Flight], None] | None = None,
) -> Flight:
    """The overview of a flight in memory that grows by a few dozen bytes a period, not
    by its records: POSE (its six fields), MSTATE (its force) and REFERENCE channels, the
    events and the waypoint lists, read window by window (`window_s` of log time), the
    same numbers `load_flight(..., images=False, types=OVERVIEW_TYPES)` gives for these
    fields. `check_crc` false leaves the chunks' CRCs to a later pass over the same
    chunks (replay's). `progress` as for `load_flight`. `types`: those of OVERVIEW_TYPES
    to gather (the plan alone needs REFERENCE). `fields`: the fields kept of each type
    (None: all), a type of `types` left out is read but not kept; `on_window` sees each
    window as read (its channels of `types`, whole), for a reader that reduces them."""
    with _opened(path, True) as log:
        origin = log.start_ns
        start = origin + round(start_s * 1e9) if start_s is not None else origin
        limit = origin + round(end_s * 1e9) if end_s is not None else log.end_ns + 1
        if end_s is not None and start_s is not None and end_s < start_s:
            raise ViewerError(f"--end ({end_s} s) is before --start ({start_s} s)")
        gathered: dict[tuple[PacketType, str], _Compact] = {}
        events: list[Event] = []
        lists: list[WaypointList] = []
        first: Flight | None = None
        last: int | None = None
        try:
            parts = overview_windows(log, types, start, limit, window_s, check_crc, progress)
            for part, part_last in parts:
                first = first or part
                if part_last is not None:
                    last = part_last if last is None else max(last, part_last)
                if on_window is not None:
                    on_window(part)
                for key, ch in part.channels.items():
                    if key[0] not in fields or not len(ch):
                        continue
                    col = gathered.get(key)
                    if col is None:
                        topic = layout.raw_topic(key[1], key[0].name)
                        info = log.channels.get(topic)
                        count = info.message_count if info else 0
                        col = gathered[key] = _Compact(key[0], count, fields[key[0]])
                    col.add(ch)
                events.extend(part.events)
                for w in part.waypoint_lists:  # each window starts its own list
                    if not lists or not _same_list(lists[-1], w):
                        lists.append(w)
        except DecodeError as err:
            raise LogError(
                f"{log.name}: a message does not parse, the file is damaged ({err}); "
                "`airobots recover` saves what comes before the damage"
            ) from err
        channels = {key: col.channel() for key, col in gathered.items()}
        assert first is not None
        return Flight(
            path=first.path,
            start_ns=start,
            end_ns=limit if end_s is not None else (last if last is not None else log.end_ns),
            channels=_on_clock(channels),
            images={},
            events=events,
            waypoint_lists=lists,
            attachments=first.attachments,
            metadata=first.metadata,
            topic_counts=first.topic_counts,
        )
