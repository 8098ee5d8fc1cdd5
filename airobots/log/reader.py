"""Reading flight logs back: `open_log(path) -> FlightLog`, the one reader of every command.

Built on the fast scanner (`mcap_scan`): the summary section read directly, chunks
decompressed one at a time with every CRC checked (chunk, data section, summary), so
memory stays bounded by a chunk whatever the flight's length. The raw channels are the
source of truth: decoded packets are rebuilt from them with
`airobots.codecs.decode_batch`. Times are integer ns (MCAP log time = receive time).

One verdict on a bad file, everywhere: a damaged chunk is a LogError naming the file and
`airobots recover`; a file without its summary (a recorder killed mid-flight) is read up
to its last complete chunk, with one warning line saying how much is there
(`FlightLog.complete` is False, and `check` fails it).
"""

from __future__ import annotations

import bisect
import contextlib
import itertools
import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf.message import DecodeError

from airobots.codecs import Frame, FrameAssembler, PacketType, decode_batch, record_dtype
from airobots.errors import LogError
from airobots.log import layout, schemas
from airobots.log.attachments import Attachment
from airobots.log.mcap_scan import (
    ChannelSlice,
    NoSummary,
    Summary,
    open_mapped,
    read_linear,
    read_summary,
    scan_chunks,
    select_chunks,
)
from airobots.log.pieces import closed_name, describe, flight_files, series_path, unclosed_pieces
from airobots.log.raw_datagrams import Flow, RawDatagramReader

Address = tuple[str, int]
Warn = Callable[[str], None]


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
    """Valid packets of one type: receive times (ns) and decoded records (physical units)."""

    ptype: PacketType
    time_ns: np.ndarray  # int64, one per record
    records: np.ndarray  # structured, airobots.codecs.record_dtype(ptype)
    direction: np.ndarray  # '<U3', one per record
    datagrams: int = -1  # the valid datagrams behind them (-1: one per record; WAYPOINTS: fewer)

    def __len__(self) -> int:
        return len(self.records)

    @property
    def packets(self) -> int:
        """How many datagrams: a WAYPOINTS one decodes to a record per waypoint."""
        return len(self.records) if self.datagrams < 0 else self.datagrams


@dataclass(frozen=True)
class Event:
    """One foxglove.Log record of /events."""

    time_ns: int
    level: int  # 1 debug, 2 info, 3 warning, 4 error, 5 fatal
    name: str
    message: str


@dataclass(frozen=True)
class ChannelInfo:
    """One channel: topic, schema name, message count."""

    channel_id: int
    topic: str
    schema_name: str
    message_count: int


@dataclass(frozen=True)
class RawMessage:
    """One message as stored: topic, log time (ns), serialized payload."""

    topic: str
    log_time_ns: int
    payload: memoryview


def _stderr(line: str) -> None:
    sys.stderr.write(f"warning: {line}\n")


def _empty_packets(ptype: PacketType) -> PacketArrays:
    return PacketArrays(
        ptype, np.empty(0, np.int64), np.empty(0, record_dtype(ptype)), np.empty(0, "<U3")
    )


class _Opened:
    """One MCAP file of a flight while a pass reads it: mapped, its summary read (or rebuilt
    from its chunks)."""

    def __init__(self, path: Path, warn: Warn | None) -> None:
        self.name = str(path)
        self.mm = open_mapped(path)
        self.complete = True
        self.warning: str | None = None
        try:
            try:
                self.summary: Summary = read_summary(self.mm, self.name)
            except NoSummary:
                self.summary, cut = read_linear(self.mm, self.name)
                self.complete = False
                span = (self.summary.end_ns - self.summary.start_ns) / 1e9
                self.warning = (
                    f"{self.name} has no summary section (the recorder was stopped before "
                    f"closing it): reading {self.summary.message_count} messages, {span:.3f} s, "
                    f"in {cut.chunks} complete chunks, {cut.good_bytes} of {cut.file_bytes} "
                    "bytes; `airobots recover` writes a complete copy"
                )
                if warn is not None:
                    warn(self.warning)
        except Exception:
            self.close()
            raise
        s = self.summary
        self.topic_ids = {topic: cid for cid, (topic, _) in s.channels.items()}
        self.topic_of = {cid: topic for cid, (topic, _) in s.channels.items()}
        self.bulk_sets = _bulk_sets(s, self.topic_of)

    def ids(self, topics: Iterable[str] | None) -> set[int]:
        if topics is None:
            return set(self.topic_ids.values())
        return {self.topic_ids[t] for t in topics if t in self.topic_ids}

    def close(self) -> None:
        # a damaged chunk's traceback (or a caller) may still hold views into the map: it
        # closes when they go; that error, not a BufferError, is what the user must see
        with contextlib.suppress(BufferError):
            self.mm.close()


class _Piece:
    """One file of a flight as the flight keeps it between passes: what finds and orders it
    (a few numbers), so that a set of thousands of pieces costs no summary each; a pass
    opens its file and summary when it reaches it (`opened`) and releases them after. A
    flight of one file keeps that file open (`keep`): its passes re-read nothing."""

    __slots__ = (
        "_kept",
        "chunk_count",
        "complete",
        "end_ns",
        "file_index",
        "message_count",
        "name",
        "path",
        "recording_start",
        "start_ns",
        "warning",
    )

    def __init__(self, path: Path, first: _Opened, keep: bool) -> None:
        s = first.summary
        meta = s.metadata.get(layout.METADATA_NAME, {})
        self.path = path
        self.name = first.name
        self.complete = first.complete
        self.warning = first.warning
        self.message_count = s.message_count
        self.start_ns = s.start_ns
        self.end_ns = s.end_ns
        self.chunk_count = len(s.chunks)
        self.recording_start: str | None = meta.get("start_time_ns")
        self.file_index: str | None = meta.get("file_index")
        self._kept: _Opened | None = first if keep else None

    @contextlib.contextmanager
    def opened(self) -> Iterator[_Opened]:
        """The file mapped and its summary, for one pass; released after unless kept."""
        if self._kept is not None:
            yield self._kept
            return
        piece = _Opened(self.path, None)  # its warning was given when the flight opened
        try:
            yield piece
        finally:
            piece.close()

    def close(self) -> None:
        if self._kept is not None:
            self._kept.close()


class FlightLog:
    """An MCAP flight log opened for reading. Use as a context manager or call close().

    `path` is one file or the set of one flight (the pieces of a split recording, a
    folder, a glob: `airobots.log.pieces`), read as one log: pieces in the order of
    their first message, channels merged by topic, counts summed, metadata of the first
    piece, attachments of all. `warn` takes the one warning line of each file without
    summary (default: stderr). Opening a set reads each piece's summary once and keeps a
    few numbers a piece (`_Piece`); a pass opens one piece at a time, so neither time nor
    memory grows faster than the number of pieces."""

    def __init__(
        self,
        path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]],
        warn: Warn | None = _stderr,
    ) -> None:
        files = flight_files(path)
        self.paths: list[Path] = files
        self.name = describe(files) if len(files) > 1 else str(files[0])
        self._pieces: list[_Piece] = []
        merged = _Merged()
        try:
            for i, f in enumerate(files):
                opened = _Opened(f, warn)
                try:
                    piece = _Piece(f, opened, keep=len(files) == 1)
                    merged.add(piece, opened.summary, i)
                finally:
                    if len(files) > 1:  # only a few numbers a piece stay (`_Piece`)
                        opened.close()
                self._pieces.append(piece)
        except Exception:
            self.close()
            raise
        # the order of the flight, whatever the order given; empty pieces last
        order = sorted(range(len(self._pieces)), key=lambda i: _order(self._pieces[i], i))
        self._pieces = [self._pieces[i] for i in order]
        self.paths = [p.path for p in self._pieces]  # the flight's order, not the arguments'
        self.path = self._pieces[0].path if len(files) == 1 else series_path(files)
        self.complete = all(p.complete for p in self._pieces)
        warnings = [p.warning for p in self._pieces if p.warning is not None]
        try:
            gap = _one_recording(self._pieces)
        except LogError:
            self.close()
            raise
        if gap is not None:
            warnings.append(gap)
            if warn is not None:
                warn(gap)
        # why the log is not the whole flight, for `check` to fail it on: a cut file, a
        # piece never closed, a piece missing
        cut = [p.name for p in self._pieces if not p.complete]
        self.incomplete: str | None = (
            f"{cut[0]} was cut short (its recorder never closed it): `airobots recover {cut[0]} "
            "-o FIXED`, then check FIXED"
            if cut
            else None
        )
        unclosed = unclosed_pieces(files)
        if unclosed:
            self.complete = False
            side = unclosed[0]
            recover = f"`airobots recover {side} -o {closed_name(side)}`"
            line = (
                f"{self.name}: the recording's piece {', '.join(u.name for u in unclosed)} was "
                f"never closed (its recorder killed or interrupted) and is not read: {recover} "
                "adds it to the set"
            )
            warnings.append(line)
            self.incomplete = f"its piece {side.name} was never closed: {recover}, then check"
            if warn is not None:
                warn(line)
        if gap is not None and self.incomplete is None:
            self.incomplete = "a piece of the recording is missing (see the warning)"
        self.warning: str | None = "; ".join(warnings) if warnings else None
        full = [p for p in self._pieces if p.message_count]
        self.start_ns: int = min((p.start_ns for p in full), default=self._pieces[0].start_ns)
        self.end_ns: int = max((p.end_ns for p in full), default=self._pieces[0].end_ns)
        self.message_count: int = sum(p.message_count for p in self._pieces)
        try:
            self.channels: dict[str, ChannelInfo] = merged.channels()
        except LogError:
            self.close()
            raise
        self.metadata: dict[str, dict[str, str]] = merged.metadata
        self.attachments: dict[str, Attachment] = merged.attachments()

    @property
    def chunk_count(self) -> int:
        """How many MCAP chunks the flight's files hold (the unit of progress)."""
        return sum(p.chunk_count for p in self._pieces)

    def _corrupt(self, err: Exception, what: str) -> LogError:
        detail = str(err) or type(err).__name__
        return LogError(
            f"{self.name}: cannot read {what}, the file is damaged ({detail}); "
            "`airobots recover` saves what comes before the damage"
        )

    # -- generic -----------------------------------------------------------------------

    @property
    def duration_s(self) -> float:
        """Time from the first to the last message, in s."""
        return (self.end_ns - self.start_ns) / 1e9 if self.message_count else 0.0

    def topics(self, prefix: str = "") -> list[str]:
        """Topics starting with `prefix`, sorted."""
        return sorted(t for t in self.channels if t.startswith(prefix))

    def chunks(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
        check_crc: bool = True,
    ) -> Iterator[dict[str, ChannelSlice]]:
        """The streaming core: per chunk, in file order, topic -> ChannelSlice (log times,
        payloads, offsets) of the messages of `topics` (all when None) with
        start_ns <= log time < end_ns. Payloads are views into the chunk. `check_crc`
        false: only for a first pass whose chunks a second one reads (and checks)."""
        for each in self._pieces:
            with each.opened() as piece:
                ids = piece.ids(topics)
                if not ids:
                    continue
                topic_of = piece.topic_of
                chunks = scan_chunks(
                    piece.mm, piece.summary, ids, start_ns, end_ns, piece.name, check_crc
                )
                for chunk in chunks:
                    yield {topic_of[cid]: part for cid, part in chunk.items()}

    def raw_messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[RawMessage]:
        """Stored messages in log-time order (ties in file order, as the `mcap` library, but
        telemetry ahead of camera data where the file keeps it in chunks of its own),
        one chunk (or one run of chunks whose times overlap) in memory at a time; the
        pieces of a split flight one after the other."""
        for piece in self._pieces:
            for topic, t, p in self._piece_messages(piece, topics, start_ns, end_ns):
                yield RawMessage(topic, t, p)

    def _piece_messages(
        self,
        each: _Piece,
        topics: Iterable[str] | None,
        start_ns: int | None,
        end_ns: int | None,
    ) -> Iterator[tuple[str, int, memoryview]]:
        """raw_messages as (topic, log time, payload): no object a message on the fast path."""
        with each.opened() as piece:
            yield from self._opened_messages(piece, topics, start_ns, end_ns)

    def _opened_messages(
        self,
        piece: _Opened,
        topics: Iterable[str] | None,
        start_ns: int | None,
        end_ns: int | None,
    ) -> Iterator[tuple[str, int, memoryview]]:
        ids = piece.ids(topics)
        if not ids:
            return
        topic_of = piece.topic_of
        rows = select_chunks(piece.summary, ids, start_ns, end_ns)
        table = piece.summary.chunks
        # a message is final once no later chunk can start before it: the earliest start of
        # the chunks still to come bounds what may be yielded, so consecutive chunks that
        # overlap in time hold only their overlap, never a run of the whole file
        starts_from = np.minimum.accumulate(table.start_ns[rows][::-1])[::-1]
        pending: list[tuple[int, int, int, int, memoryview]] = []
        chunks = scan_chunks(piece.mm, piece.summary, ids, start_ns, end_ns, piece.name)
        n = len(rows)
        bulk = piece.bulk_sets
        for i, chunk in enumerate(chunks):
            offset = int(table.offset[rows[i]])
            if bulk is not None:
                offset += bulk[int(table.set_id[rows[i]])]
            for cid, part in chunk.items():
                for t, p, o in zip(part.times, part.payloads, part.offsets, strict=True):
                    pending.append((t, offset, o, cid, p))
            # (time, chunk offset, record offset) never tie, so the tuples sort without a key
            pending.sort()
            later_start = int(starts_from[i + 1]) if i + 1 < n else 1 << 64
            cut = bisect.bisect_left(pending, (later_start,))
            for t, _, _, cid, p in pending[:cut]:
                yield topic_of[cid], t, p
            del pending[:cut]
        for t, _, _, cid, p in pending:
            yield topic_of[cid], t, p

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[tuple[str, int, Any]]:
        """(topic, log time ns, parsed protobuf message) in log-time order."""
        for m in self.raw_messages(topics, start_ns, end_ns):
            name = self.channels[m.topic].schema_name
            try:
                parsed = schemas.decode_message(name, bytes(m.payload))
            except DecodeError as err:
                raise self._corrupt(err, f"a {name} message on {m.topic}") from err
            yield m.topic, m.log_time_ns, parsed

    def message_times(self) -> dict[str, np.ndarray]:
        """Topic -> sorted int64 log times (ns) of all its messages."""
        times: dict[str, list[int]] = {t: [] for t in self.channels}
        for chunk in self.chunks():
            for topic, part in chunk.items():
                times[topic].extend(part.times)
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
        # a frozen dataclass's __init__ sets each field through object.__setattr__, 2/3 of
        # the cost of a datagram here: its instances are built with their __dict__ at once
        new, set_dict = object.__new__, object.__setattr__
        for time_ns, data, f in self._raw_datagrams(types, direction, start_ns, end_ns):
            dg = new(Datagram)
            set_dict(
                dg,
                "__dict__",
                {
                    "receive_time_ns": time_ns,
                    "direction": f.direction,
                    "packet_type": f.packet_type,
                    "data": data,
                    "src": f.src,
                    "dst": f.dst,
                    "valid": f.valid,
                    "reject_reason": f.reject_reason,
                },
            )
            yield dg

    def _raw_datagrams(
        self,
        types: Iterable[str] | None,
        direction: str | None,
        start_ns: int | None,
        end_ns: int | None,
    ) -> Iterator[tuple[int, bytes, Flow]]:
        """(receive time ns, data, Flow) of each datagram in arrival order: no object each."""
        topics = self.raw_topics(types, direction)
        if not topics:
            return
        read = RawDatagramReader().read
        for piece in self._pieces:
            for topic, _, payload in self._piece_messages(piece, topics, start_ns, end_ns):
                try:
                    yield read(payload)
                except DecodeError as err:
                    raise self._corrupt(err, f"a datagram on {topic}") from err

    def packet_batches(
        self,
        ptype: PacketType | str,
        direction: str | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[PacketArrays]:
        """Valid packets of one type as columnar numpy batches, one per chunk, in arrival
        order (the streaming form of `packets`)."""
        pt = ptype if isinstance(ptype, PacketType) else PacketType[ptype.upper()]
        times: list[int] = []
        dirs: list[str] = []
        data: list[bytes] = []
        size = 0
        for time_ns, payload, f in self._raw_datagrams([pt.name], direction, start_ns, end_ns):
            if f.valid:
                times.append(time_ns)
                dirs.append(f.direction)
                data.append(payload)
                size += len(payload)
                if len(data) >= _BATCH or size >= _BATCH_BYTES:
                    yield _batch(pt, times, dirs, data)
                    times, dirs, data, size = [], [], [], 0
        if data:
            yield _batch(pt, times, dirs, data)

    def channel_batches(self) -> Iterator[dict[tuple[str, str], PacketArrays]]:
        """Every raw channel's valid packets in one pass, as columnar batches keyed by
        (direction, packet type name): a dict of each channel's packets since the last,
        whenever _BATCH packets or _BATCH_BYTES of datagrams are pending (IMAGE fragments
        are large), so memory is bounded by that whatever the flight's length. Every valid
        datagram has a record: an empty WAYPOINTS list is one of count 0 (`decode_batch`)."""
        known = set(PacketType.__members__)
        pending: dict[tuple[str, str], tuple[list[int], list[str], list[bytes]]] = {}
        n = size = 0
        for dg in self.datagrams():
            if not dg.valid or dg.packet_type not in known:
                continue
            key = (dg.direction, dg.packet_type)
            lists = pending.get(key)
            if lists is None:
                lists = pending[key] = ([], [], [])
            lists[0].append(dg.receive_time_ns)
            lists[1].append(dg.direction)
            lists[2].append(dg.data)
            n += 1
            size += len(dg.data)
            if n >= _BATCH or size >= _BATCH_BYTES:
                yield {
                    k: _batch(PacketType[k[1]], *v, empty_lists=True) for k, v in pending.items()
                }
                pending, n, size = {}, 0, 0
        if pending:
            yield {k: _batch(PacketType[k[1]], *v, empty_lists=True) for k, v in pending.items()}

    def packets(self, ptype: PacketType | str, direction: str | None = None) -> PacketArrays:
        """All valid packets of one type as numpy arrays (through decode_batch)."""
        pt = ptype if isinstance(ptype, PacketType) else PacketType[ptype.upper()]
        parts = list(self.packet_batches(pt, direction))
        if not parts:
            return _empty_packets(pt)
        if len(parts) == 1:
            return parts[0]
        return PacketArrays(
            pt,
            np.concatenate([p.time_ns for p in parts]),
            np.concatenate([p.records for p in parts]),
            np.concatenate([p.direction for p in parts]),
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
        """Unmap the file of a one-file flight (a set's are unmapped after each pass)."""
        for piece in self._pieces:
            piece.close()

    def __enter__(self) -> FlightLog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# where a bulk chunk's messages sort among others of the same log time (`_bulk_sets`)
_BULK_RANK = 1 << 62


def _bulk_sets(summary: Summary, topic_of: dict[int, str]) -> list[int] | None:
    """Per channel set of the chunk table, what `raw_messages` adds to a chunk's offset to
    rank its messages among others of the same log time: `_BULK_RANK` for a set of bulk
    channels alone (camera frames, IMAGE fragments, `layout.is_bulk_topic`), else 0. None
    (file order at ties, as before) unless the file keeps them in chunks of their own: there
    a tie between the two kinds of chunk would otherwise go by which closed first, which a
    split recording's smaller chunks change; this way telemetry comes first, whatever the
    chunking."""
    bulk = {cid for cid, topic in topic_of.items() if layout.is_bulk_topic(topic)}
    sets = summary.chunks.sets
    if not bulk or any(s & bulk and s - bulk for s in sets):
        return None
    return [_BULK_RANK if s and s <= bulk else 0 for s in sets]


def _order(piece: _Piece, i: int) -> tuple[bool, int, int]:
    """A piece's place in the flight: by its first message, empty pieces last, ties in the
    order given (`i`)."""
    return piece.message_count == 0, piece.start_ns, i


class _Merged:
    """The channels, metadata and attachments of a flight's pieces, merged one piece at a
    time as they are opened (in the order given) into what reading them in the flight's
    order gives: channels merged by topic (the id and schema of the topic's first piece,
    counts summed), metadata of the first piece, attachments of all (the first of a name)."""

    def __init__(self) -> None:
        # topic -> schema -> (place of its first piece, channel's rank there, id, that
        # piece's name); topic -> message count
        self._topics: dict[str, dict[str, tuple[tuple[bool, int, int], int, int, str]]] = {}
        self._counts: dict[str, int] = {}
        self._first: tuple[bool, int, int] | None = None
        self.metadata: dict[str, dict[str, str]] = {}
        self._attachments: dict[str, tuple[tuple[tuple[bool, int, int], int], Attachment]] = {}

    def add(self, piece: _Piece, s: Summary, i: int) -> None:
        place = _order(piece, i)
        if self._first is None or place < self._first:
            self._first, self.metadata = place, dict(s.metadata)
        for rank, (cid, (topic, schema)) in enumerate(s.channels.items()):
            self._counts[topic] = self._counts.get(topic, 0) + s.channel_counts.get(cid, 0)
            kinds = self._topics.setdefault(topic, {})
            known = kinds.get(schema)
            if known is None or (place, rank) < known[:2]:
                kinds[schema] = (place, rank, cid, piece.name)
        for rank, (name, att) in enumerate(s.attachments.items()):
            had = self._attachments.get(name)
            if had is None or (place, rank) < had[0]:
                self._attachments[name] = ((place, rank), att)

    def channels(self) -> dict[str, ChannelInfo]:
        """Topic -> ChannelInfo, in the order of the topics' first appearance in the flight;
        LogError for a topic of two schemas (its first piece of another schema named)."""
        clashes = []
        for topic, kinds in self._topics.items():
            if len(kinds) > 1:
                known, *others = sorted(kinds.items(), key=lambda kv: kv[1][:2])
                for schema, (place, rank, _, name) in others:
                    clashes.append((place, rank, name, topic, schema, known[0]))
        if clashes:
            _, _, name, topic, schema, first = min(clashes)
            raise LogError(
                f"{name}: {topic} is {schema} here but {first} in an earlier piece: not one flight"
            )
        firsts = {topic: next(iter(kinds.items())) for topic, kinds in self._topics.items()}
        out = {}
        for topic, (schema, (_, _, cid, _)) in sorted(firsts.items(), key=lambda kv: kv[1][1][:2]):
            out[topic] = ChannelInfo(cid, topic, schema, self._counts[topic])
        return out

    def attachments(self) -> dict[str, Attachment]:
        """Name -> the first attachment of that name in the flight's order."""
        ordered = sorted(self._attachments.items(), key=lambda kv: kv[1][0])
        return {name: att for name, (_, att) in ordered}


def _one_recording(pieces: Sequence[_Piece]) -> str | None:
    """Several files are one flight only as the pieces of one recording (the same recorder
    start, numbered by file_index): LogError for files of different flights; the warning
    for pieces missing from the series, None when it is whole."""
    full = [p for p in pieces if p.message_count]
    if len(full) < 2:
        return None
    starts = {p.recording_start for p in full}
    if None in starts or len(starts) > 1 or any(p.file_index is None for p in full):
        names = ", ".join(Path(p.name).name for p in full[:3]) + (" ..." if len(full) > 3 else "")
        raise LogError(
            f"{names}: not the pieces of one recording (each was started on its own); "
            "give one flight's file, or the pieces of one split recording"
        )
    # an empty piece of the same recording (a rotation before its first batch) is there too
    for p in pieces:
        same = p.recording_start in starts and (p.file_index or "").isdigit()
        if not p.message_count and same:
            full.append(p)
    index = sorted(int(p.file_index or "") for p in full)
    if len(set(index)) < len(index):  # a copy of a piece beside it: read once, not twice
        twice = next(i for i, j in itertools.pairwise(index) if i == j)
        names = ", ".join(Path(p.name).name for p in full if int(p.file_index or "") == twice)
        raise LogError(f"{names}: the same piece {twice:03d} of one recording twice; give it once")
    missing = sorted(set(range(0, index[-1] + 1)) - set(index))
    if not missing:
        return None
    listed = ", ".join(f"{i:03d}" for i in missing[:5]) + (" ..." if len(missing) > 5 else "")
    return (
        f"{describe([Path(p.name) for p in full])}: piece {listed} of the recording is missing: "
        "the flight has a gap there"
    )


_BATCH = 8192  # packets per columnar batch: bounded memory, still a few big numpy calls
_BATCH_BYTES = 16 << 20  # and datagram bytes: IMAGE fragments are ~50 kB each


def _batch(
    pt: PacketType,
    times: list[int],
    dirs: list[str],
    data: list[bytes],
    empty_lists: bool = False,
) -> PacketArrays:
    batch = decode_batch(pt, data, empty_lists)
    idx = batch.index
    return PacketArrays(
        pt,
        np.asarray(times, dtype=np.int64)[idx],
        batch.records,
        np.asarray(dirs, dtype="<U3")[idx],
        len(data) - sum(batch.rejected.values()),
    )


def open_log(
    path: str | os.PathLike[str] | Sequence[str | os.PathLike[str]], warn: Warn | None = _stderr
) -> FlightLog:
    """Open an MCAP flight log (a file or the set of one flight: `airobots.log.pieces`);
    raises LogError if it is missing or unreadable. A file
    without its summary section is read up to its last complete chunk, with one warning
    line through `warn` (`log.complete` is then False)."""
    return FlightLog(path, warn)
