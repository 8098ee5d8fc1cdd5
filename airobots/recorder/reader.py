"""Reading flight logs back: `open_log(path) -> FlightLog`.

The raw channels are the source of truth: decoded packets are rebuilt from
them with `airobots.codecs.decode_batch`, so a log recorded with decoded
channels filtered out reads the same. Times are integer ns (MCAP log time =
receive time).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from google.protobuf.message import DecodeError
from mcap.reader import SeekingReader

from airobots.codecs import Frame, FrameAssembler, PacketType, decode_batch, record_dtype
from airobots.errors import LogError
from airobots.recorder import layout, schemas

Address = tuple[str, int]


@dataclass(frozen=True)
class Datagram:
    """One datagram as it crossed the wire."""

    receive_time_ns: int
    direction: str  # 'in' (to the vehicle) or 'out'
    packet_type: str  # PacketType name, or 'UNKNOWN'
    data: bytes
    src: Address
    dst: Address
    valid: bool
    reject_reason: str  # '' when valid


@dataclass(frozen=True)
class PacketArrays:
    """All valid packets of one type: receive times (ns) and decoded records (physical units)."""

    ptype: PacketType
    time_ns: np.ndarray  # int64, one per record
    records: np.ndarray  # structured, airobots.codecs.record_dtype(ptype)
    direction: np.ndarray  # '<U3', one per record

    def __len__(self) -> int:
        return len(self.records)


@dataclass(frozen=True)
class Event:
    """One foxglove.Log record of /events."""

    time_ns: int
    level: int  # 1 debug, 2 info, 3 warning, 4 error, 5 fatal
    name: str
    message: str


@dataclass(frozen=True)
class Attachment:
    """A file stored in the log (vehicle, scene, mission)."""

    name: str
    media_type: str
    data: bytes
    log_time_ns: int


@dataclass(frozen=True)
class ChannelInfo:
    """One channel: topic, schema name, message count."""

    channel_id: int
    topic: str
    schema_name: str
    message_count: int


def _raw_fields(msg: Any) -> Datagram:
    return Datagram(
        receive_time_ns=msg.receive_time_ns,
        direction=msg.direction,
        packet_type=msg.packet_type,
        data=msg.data,
        src=(msg.src_host, msg.src_port),
        dst=(msg.dst_host, msg.dst_port),
        valid=msg.valid,
        reject_reason=msg.reject_reason,
    )


class FlightLog:
    """An indexed MCAP flight log opened for reading. Use as a context manager or call close()."""

    def __init__(self, path: str | os.PathLike[str], repair: bool = True) -> None:
        self.path = Path(path)
        self.recovered: Any = None  # a RecoverReport when the file had to be repaired to read it
        self._tmp: tempfile.TemporaryDirectory[str] | None = None
        if not self.path.is_file():
            what = "is a folder, not a file" if self.path.is_dir() else "no such file"
            raise LogError(f"cannot open {self.path}: {what}")
        problem = self._open(self.path)
        if problem is not None:
            if not repair:
                raise LogError(
                    f"{self.path} is not a complete MCAP file ({problem}); try `airobots recover`"
                )
            from airobots.recorder.recover import recover

            self._tmp = tempfile.TemporaryDirectory(prefix="airobots-")
            fixed = Path(self._tmp.name) / self.path.name
            self.recovered = recover(self.path, fixed)
            problem = self._open(fixed)
            if problem is not None:
                self._tmp.cleanup()
                raise LogError(f"{self.path} is not readable: {problem}")
        summary = self._summary
        stats = summary.statistics
        assert stats is not None  # _open checked it
        self.start_ns: int = stats.message_start_time
        self.end_ns: int = stats.message_end_time
        self.message_count: int = stats.message_count
        self.channels: dict[str, ChannelInfo] = {}
        for cid, ch in summary.channels.items():
            schema = summary.schemas.get(ch.schema_id)
            self.channels[ch.topic] = ChannelInfo(
                cid,
                ch.topic,
                schema.name if schema else "",
                stats.channel_message_counts.get(cid, 0),
            )
        try:
            self.metadata: dict[str, dict[str, str]] = {
                m.name: dict(m.metadata) for m in self._reader.iter_metadata()
            }
            self.attachments: dict[str, Attachment] = {
                a.name: Attachment(a.name, a.media_type, a.data, a.log_time)
                for a in self._reader.iter_attachments()
            }
        except Exception as err:  # an offset or record torn by the damage
            self.close()
            raise self._corrupt(err, "its metadata and attachments") from err

    def _open(self, path: Path) -> str | None:
        """Open `path` and read its summary; the reason when that fails."""
        try:
            self._file: IO[bytes] = open(path, "rb")  # noqa: SIM115
        except OSError as err:
            raise LogError(f"cannot open {path}: {err.strerror or err}") from err
        try:
            # chunk CRCs catch damage that still decompresses (garbage records, not errors);
            # a CRC costs far less than the library's per-message Python work
            self._reader = SeekingReader(self._file, validate_crcs=True)
            summary = self._reader.get_summary()
        except Exception as err:  # McapError, struct.error and friends from a torn footer
            self._file.close()
            return str(err) or type(err).__name__
        if summary is None or summary.statistics is None:
            self._file.close()
            return "no summary section"
        self._summary = summary
        return None

    def _corrupt(self, err: Exception, what: str = "its messages") -> LogError:
        detail = str(err) or type(err).__name__
        return LogError(
            f"{self.path}: cannot read {what}, the file is damaged ({detail}); "
            "`airobots recover` saves what comes before the damage"
        )

    def _iter_messages(self, **kwargs: Any) -> Iterator[tuple[Any, Any, Any]]:
        """The mcap library's iter_messages, its errors on a damaged chunk (zstd or lz4
        decompression, CRC, record parsing) turned into a LogError naming the file."""
        records = self._reader.iter_messages(**kwargs)
        while True:
            try:
                item = next(records)
            except StopIteration:
                return
            except Exception as err:  # ZstdError, McapError, struct.error, KeyError, ...
                raise self._corrupt(err) from err
            yield item

    # -- generic -----------------------------------------------------------------------

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message, in s."""
        return (self.end_ns - self.start_ns) / 1e9 if self.message_count else 0.0

    def topics(self, prefix: str = "") -> list[str]:
        """Topics starting with `prefix`, sorted."""
        return sorted(t for t in self.channels if t.startswith(prefix))

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, Any]]:
        """(topic, log time ns, parsed protobuf message) in log-time order."""
        wanted = None if topics is None else [t for t in topics if t in self.channels]
        if wanted is not None and not wanted:
            return
        for schema, channel, message in self._iter_messages(
            topics=wanted, starting_at=start_ns, ending_before=end_ns
        ):
            name = schema.name if schema else ""
            try:
                parsed = schemas.decode_message(name, message.data)
            except DecodeError as err:
                raise self._corrupt(err, f"a {name} message on {channel.topic}") from err
            yield channel.topic, message.log_time, parsed

    def message_times(self) -> dict[str, np.ndarray]:
        """Topic -> sorted int64 log times (ns) of all its messages."""
        times: dict[str, list[int]] = {t: [] for t in self.channels}
        for _, channel, message in self._iter_messages(log_time_order=False):
            times[channel.topic].append(message.log_time)
        return {t: np.sort(np.asarray(v, dtype=np.int64)) for t, v in times.items()}

    # -- raw datagrams ---------------------------------------------------------------

    def raw_topics(
        self, types: Iterable[str] | None = None, direction: str | None = None
    ) -> list[str]:
        """Raw topics, optionally of some packet type names and one direction."""
        wanted = None if types is None else {t.upper() for t in types}
        out = []
        for topic in self.channels:
            parsed = layout.parse_raw_topic(topic)
            if parsed is None:
                continue
            d, name = parsed
            if (direction is None or d == direction) and (wanted is None or name in wanted):
                out.append(topic)
        return sorted(out)

    def datagrams(
        self,
        types: Iterable[str] | None = None,
        direction: str | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[Datagram]:
        """Every recorded datagram in arrival order, optionally filtered."""
        topics = self.raw_topics(types, direction)
        if not topics:
            return
        cls: Any = schemas.message_class(schemas.RAW_DATAGRAM)
        msg = cls()
        for _, channel, message in self._iter_messages(
            topics=topics, starting_at=start_ns, ending_before=end_ns
        ):
            try:
                msg.ParseFromString(message.data)
            except DecodeError as err:
                raise self._corrupt(err, f"a datagram on {channel.topic}") from err
            yield _raw_fields(msg)

    def packets(self, ptype: PacketType | str, direction: str | None = None) -> PacketArrays:
        """All valid packets of one type as numpy arrays (through decode_batch)."""
        pt = ptype if isinstance(ptype, PacketType) else PacketType[ptype.upper()]
        times: list[int] = []
        dirs: list[str] = []
        data: list[bytes] = []
        for dg in self.datagrams([pt.name], direction):
            if dg.valid:
                times.append(dg.receive_time_ns)
                dirs.append(dg.direction)
                data.append(dg.data)
        if not data:
            return PacketArrays(
                pt, np.empty(0, np.int64), np.empty(0, record_dtype(pt)), np.empty(0, "<U3")
            )
        batch = decode_batch(pt, data)
        idx = batch.index
        return PacketArrays(
            pt,
            np.asarray(times, dtype=np.int64)[idx],
            batch.records,
            np.asarray(dirs, dtype="<U3")[idx],
        )

    def frames(self, camera: int | None = None) -> Iterator[tuple[int, Frame]]:
        """(receive time ns of the last fragment, Frame), reassembled from raw IMAGE fragments."""
        assembler = FrameAssembler()
        for dg in self.datagrams([PacketType.IMAGE.name]):
            if not dg.valid:
                continue
            frame = assembler.feed_datagram(dg.data)
            if frame is not None and (camera is None or frame.camera == camera):
                yield dg.receive_time_ns, frame

    def events(self) -> list[Event]:
        """The /events records (button edges, watchdog, rejections, mode changes)."""
        out = []
        for _, t, msg in self.messages([layout.TOPIC_EVENTS]):
            out.append(Event(t, int(msg.level), msg.name, msg.message))
        return out

    # -- lifetime --------------------------------------------------------------------

    def close(self) -> None:
        """Close the file (and drop a repaired copy)."""
        self._file.close()
        if self._tmp is not None:
            self._tmp.cleanup()

    def __enter__(self) -> FlightLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_log(path: str | os.PathLike[str], repair: bool = True) -> FlightLog:
    """Open an MCAP flight log. A truncated one (a crash, a full disk) is repaired
    into a temporary copy first (`log.recovered` says what was lost) unless
    `repair` is False; raises LogError if it is missing or unreadable."""
    return FlightLog(path, repair)
