"""A fast pass over the chunks of an indexed MCAP file: (channel, log time, payload) of the
messages of some channels.

The `mcap` library builds a Python object per record and merges chunks on a
heap, about 60 us a message; a 10-minute flight holds over a million records.
This reads the summary section itself (channels, chunk index, statistics,
attachments, metadata: the `mcap` library takes a second for the 6,000
chunk indexes of a 10-minute flight), decompresses the chunks one by one
(threads were slower: memory bandwidth, not the CPU, bounds zstd here) and
walks the records with one struct call each, so a flight is read in seconds.
Messages come in file order, which the recorder writes in log-time order.
"""

from __future__ import annotations

import contextlib
import mmap
import os
import struct
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import NamedTuple, overload

import numpy as np

from airobots.errors import LogError
from airobots.log.attachments import Attachment
from airobots.log.chunk_table import (
    CHUNK_INDEX_HEAD,
    ChunkRef,
    ChunkTable,
    ChunkTableBuilder,
    map_channels,
)
from airobots.log.fast_crc import crc32

_CHUNK_HEAD = struct.Struct("<QQQI")  # message start, end, uncompressed size, crc
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_RECORD = struct.Struct("<BQ")  # opcode, length
_MESSAGE = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time
_MESSAGE_HEAD = struct.Struct("<BQH4xQ")  # opcode, length, then a message's channel, log time
_INDEX_PAIR = struct.Struct("<HQ")
_LENGTH_BYTES = np.arange(1, 9)
_U64_END = 1 << 64  # a record's u64 length follows its opcode
MAGIC = b"\x89MCAP0\r\n"
OP_INVALID = 0x00  # reserved by the MCAP spec: never a record
OP_HEADER = 0x01
_HEADER_MAX_BYTES = 1 << 16  # a header holds two short strings: longer is no header
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_METADATA = 0x0C
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA_INDEX = 0x0D
OP_DATA_END = 0x0F
_RECOVER = "`airobots recover` saves what comes before the damage"


class NoSummary(LogError):
    """The file has no footer or no summary section: a recorder stopped mid-flight."""


def _decompressor(name: str) -> Callable[[bytes, int], bytes]:
    if name == "zstd":
        import zstandard

        def zstd(data: bytes, size: int) -> bytes:
            # a fresh context per call: contexts are not thread-safe
            return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)

        return zstd
    if name == "lz4":
        import lz4.frame

        return lambda data, size: lz4.frame.decompress(data)
    if name == "":
        return lambda data, size: data
    raise LogError(f"unsupported MCAP chunk compression {name!r}")


def _chunk_head(raw: bytes) -> tuple[str, int, int, int, int]:
    """A chunk record's compression, uncompressed size, CRC, and where its compressed
    records start and how long they are."""
    pos = 9
    _, _, size, crc = _CHUNK_HEAD.unpack_from(raw, pos)
    pos += _CHUNK_HEAD.size
    (name_len,) = _U32.unpack_from(raw, pos)
    pos += 4
    compression = raw[pos : pos + name_len].decode()
    pos += name_len
    (length,) = _U64.unpack_from(raw, pos)
    return compression, size, crc, pos + 8, length


def _chunk_records(
    raw: bytes, check_crc: bool = True, buffers: RecordBuffers | None = None
) -> bytes | bytearray:
    """The decompressed records of one chunk record (opcode and length included), its CRC
    checked: damage that still decompresses gives garbage records, not an error. With
    `buffers`, a zstd chunk is decompressed into one of them."""
    compression, size, crc, pos, length = _chunk_head(raw)
    if buffers is not None and compression == "zstd":
        records: bytes | bytearray = buffers.decompress(raw[pos : pos + length], size)
    else:
        records = _decompressor(compression)(raw[pos : pos + length], size)
    if check_crc and crc and crc32(records) != crc:
        raise LogError("its CRC does not match")
    return records


def unexported(buf: bytearray) -> bool:
    """Whether no view of `buf` is alive (a payload's memoryview, a numpy array or an Arrow
    buffer over it): a bytearray with a live export cannot be resized."""
    try:
        buf.append(0)
    except BufferError:
        return False
    del buf[-1]
    return True


class RecordBuffers:
    """A few bytearrays that chunks are decompressed into, each reused once nothing views
    it any more (a reader that keeps a payload's view keeps its buffer from reuse, so no
    record is ever overwritten under it). Filling fresh pages runs at ~0.3 GB/s on the
    shared VM against ~5 GB/s reused, and an hour of stereo is ~45 GB of records. One
    thread uses it (chunks decompress on the reading thread)."""

    # the last chunk read, which its reader still views while the next decompresses, the
    # one before it (free again), and a spare for a reader that holds views a chunk longer
    KEEP = 3

    def __init__(self, keep: int = KEEP) -> None:
        self._free: list[bytearray] = []
        self._keep = keep

    def take(self, size: int) -> bytearray:
        """A buffer of `size` bytes: a kept one nothing views (its old bytes, not zeros),
        else a new one."""
        for i, buf in enumerate(self._free):
            if unexported(buf):
                self._free.pop(i)
                if len(buf) > size:
                    del buf[size:]
                elif len(buf) < size:
                    buf.extend(bytes(size - len(buf)))
                return buf
        return bytearray(size)

    def give(self, buf: bytes | bytearray) -> None:
        """Hand a buffer back once its user is done with it (views may remain)."""
        if isinstance(buf, bytearray) and len(self._free) < self._keep:
            self._free.append(buf)

    def decompress(self, data: bytes, size: int) -> bytearray:
        """A zstd frame of `size` bytes decompressed into a reused buffer."""
        import zstandard

        buf = self.take(size)
        # a fresh context per call: contexts are not thread-safe
        reader = zstandard.ZstdDecompressor().stream_reader(data)
        n = 0
        with memoryview(buf) as view:
            while n < size:
                got = reader.readinto(view[n:])
                if not got:
                    break
                n += got
        if n != size or reader.read(1):
            raise LogError(f"it decompresses to other than its {size} bytes")
        return buf


@dataclass(frozen=True)
class Summary:
    """An MCAP file's summary section: channels, chunks, statistics, attachments, metadata."""

    channels: dict[int, tuple[str, str]]  # id -> (topic, schema name)
    chunks: ChunkTable  # in file order, a row each (`ChunkRef`s built one at a time)
    message_count: int
    start_ns: int
    end_ns: int
    channel_counts: dict[int, int]
    attachments: dict[str, Attachment]
    metadata: dict[str, dict[str, str]]


class _Cursor:
    """Little-endian reads from a buffer, MCAP's string and map encodings."""

    def __init__(self, buf: bytes | bytearray | mmap.mmap, pos: int) -> None:
        self.buf, self.pos = buf, pos

    def u16(self) -> int:
        (v,) = _U16.unpack_from(self.buf, self.pos)
        self.pos += 2
        return int(v)

    def u32(self) -> int:
        (v,) = _U32.unpack_from(self.buf, self.pos)
        self.pos += 4
        return int(v)

    def u64(self) -> int:
        (v,) = _U64.unpack_from(self.buf, self.pos)
        self.pos += 8
        return int(v)

    def text(self) -> str:
        n = self.u32()
        out = bytes(self.buf[self.pos : self.pos + n]).decode("utf-8")
        self.pos += n
        return out

    def blob(self, n: int) -> bytes:
        out = bytes(self.buf[self.pos : self.pos + n])
        self.pos += n
        return out


def read_summary(mm: mmap.mmap, name: str) -> Summary:
    """Parse the summary section of an MCAP file mapped in memory; LogError if it has none."""
    size = len(mm)
    footer_at = size - 8 - 29
    if size < 8 + 29 + 8 or bytes(mm[size - 8 :]) != MAGIC or mm[footer_at] != OP_FOOTER:
        raise NoSummary(f"{name} is not a complete MCAP file (no footer); try `airobots recover`")
    footer = _Cursor(mm, footer_at + 9)
    summary_start, offsets_start, summary_crc = footer.u64(), footer.u64(), footer.u32()
    if summary_start == 0:
        raise NoSummary(f"{name} has no summary section; try `airobots recover`")
    if summary_start > footer_at:
        raise LogError(f"{name}: its footer points past the end of the file; {_RECOVER}")
    # the summary CRC covers the summary section and the footer up to the CRC itself
    if summary_crc and _crc_of(mm, summary_start, footer_at + 9 + 16) != summary_crc:
        raise LogError(f"{name}: its summary section is damaged (CRC); {_RECOVER}")
    _check_data_crc(mm, summary_start, name)
    end = offsets_start or footer_at
    schemas: dict[int, str] = {}
    raw_channels: dict[int, tuple[str, int]] = {}
    chunks = ChunkTableBuilder(mm)
    attachment_at: list[int] = []
    metadata_at: list[int] = []
    count, start_ns, end_ns = 0, 0, 0
    n_attachments = n_metadata = 0
    has_statistics = False
    counts: dict[int, int] = {}
    pos = summary_start
    while pos < end:
        opcode, length = _RECORD.unpack_from(mm, pos)
        c = _Cursor(mm, pos + 9)
        if opcode == OP_SCHEMA:
            sid = c.u16()
            schemas[sid] = c.text()
        elif opcode == OP_CHANNEL:
            cid, sid = c.u16(), c.u16()
            raw_channels[cid] = (c.text(), sid)
        elif opcode == OP_CHUNK_INDEX:
            t0, t1, offset, chunk_len, map_len = CHUNK_INDEX_HEAD.unpack_from(mm, c.pos)
            map_at = c.pos + CHUNK_INDEX_HEAD.size
            if map_len % _INDEX_PAIR.size or map_at + map_len > pos + 9 + length:
                raise LogError(f"{name}: a chunk index at byte {pos} is damaged; {_RECOVER}")
            # the (u16 channel, u64 offset) pairs stay in the file, read when it is visited
            ids = map_channels(mm, map_at, map_len)
            chunks.add(t0, t1, offset, chunk_len, ids, map_at, map_len)
        elif opcode == OP_ATTACHMENT_INDEX:
            attachment_at.append(c.u64())
        elif opcode == OP_METADATA_INDEX:
            metadata_at.append(c.u64())
        elif opcode == OP_STATISTICS:
            has_statistics = True
            count = c.u64()
            c.pos += 2 + 4  # schema and channel counts
            n_attachments, n_metadata = c.u32(), c.u32()
            c.pos += 4  # chunk count
            start_ns, end_ns = c.u64(), c.u64()
            map_end = c.u32() + c.pos
            while c.pos < map_end:
                cid = c.u16()
                counts[cid] = c.u64()
        pos += 9 + length
    if not len(chunks) and not has_statistics:
        # a summary that indexes nothing (a writer told to write no indexes): the data
        # section is read as a file without a summary is, or it would read as empty
        return read_linear(mm, name)[0]
    missing_chunks = not len(chunks) and count > 0
    if missing_chunks or len(attachment_at) < n_attachments or len(metadata_at) < n_metadata:
        # written without some summary indexes: find those records by walking the data
        _linear(mm, summary_start, chunks if missing_chunks else None, attachment_at, metadata_at)
    attachments = {}
    for at in attachment_at:
        att = _attachment(mm, at)
        attachments[att.name] = att
    metadata = {}
    for at in metadata_at:
        c = _Cursor(mm, at + 9)
        meta_name = c.text()
        map_end = c.u32() + c.pos
        pairs = {}
        while c.pos < map_end:
            key = c.text()
            pairs[key] = c.text()
        metadata[meta_name] = pairs
    channels = {cid: (topic, schemas.get(sid, "")) for cid, (topic, sid) in raw_channels.items()}
    table = chunks.build()  # in file order
    # parsed: its pages (1 MB of a 30-minute flight's chunk indexes) leave the resident set
    _release(mm, summary_start, size)
    return Summary(channels, table, count, start_ns, end_ns, counts, attachments, metadata)


def _attachment(mm: mmap.mmap, at: int) -> Attachment:
    """The Attachment record at file offset `at`."""
    c = _Cursor(mm, at + 9)
    log_time = c.u64()
    c.pos += 8  # create time
    name, media_type = c.text(), c.text()
    return Attachment(name, media_type, c.blob(c.u64()), log_time)


def _crc_of(mm: mmap.mmap, start: int, end: int) -> int:
    """The CRC-32 of [start, end) of the file, read in place: a slice of the map is a copy
    (the summary of an hour of stereo is 12 MB, a data section hundreds)."""
    with memoryview(mm) as view, view[start:end] as part:
        return int(crc32(part))


def _check_data_crc(mm: mmap.mmap, summary_start: int, name: str) -> None:
    """The DataEnd record's CRC of everything before it, when the writer computed one."""
    at = summary_start - 13
    if at < len(MAGIC) or mm[at] != OP_DATA_END or _U64.unpack_from(mm, at + 1)[0] != 4:
        return
    (crc,) = _U32.unpack_from(mm, at + 9)
    if crc and _crc_of(mm, 0, at) != crc:
        raise LogError(f"{name}: its data section is damaged (CRC); {_RECOVER}")


@dataclass(frozen=True)
class Truncation:
    """What a linear read of a file without summary found: bytes readable, bytes in all."""

    good_bytes: int
    file_bytes: int
    chunks: int


def read_linear(mm: mmap.mmap, name: str) -> tuple[Summary, Truncation]:
    """A summary built by walking the records of a file that has none (a recorder killed
    mid-flight), up to the first record cut off; every complete chunk is decompressed (CRC
    checked) to find its channels and count its messages. LogError on a damaged chunk."""
    size = len(mm)
    if size < len(MAGIC) or bytes(mm[: len(MAGIC)]) != MAGIC:
        raise LogError(f"{name} is not an MCAP file (no magic at the start)")
    schemas: dict[int, str] = {}
    raw_channels: dict[int, tuple[str, int]] = {}
    chunks = ChunkTableBuilder()
    attachments: dict[str, Attachment] = {}
    metadata: dict[str, dict[str, str]] = {}
    counts: dict[int, int] = {}
    start_ns, end_ns = 1 << 64, 0
    pos = len(MAGIC)
    while pos + 9 <= size:
        opcode, length = _RECORD.unpack_from(mm, pos)
        if opcode == OP_INVALID:  # zeros (a file extended, never written): not a record
            raise LogError(
                f"{name}: damaged at byte {pos} (opcode 0 is no MCAP record); {_RECOVER}"
            )
        if pos == len(MAGIC) and (opcode != OP_HEADER or length > _HEADER_MAX_BYTES):
            # the spec puts a header first; noise after the magic is damage, not an empty log
            what = f"opcode {opcode:#04x}" if opcode != OP_HEADER else f"a header of {length} B"
            raise LogError(f"{name}: damaged at byte {pos} ({what} is no MCAP header); {_RECOVER}")
        if opcode in (OP_DATA_END, OP_FOOTER) or pos + 9 + length > size:
            break
        if opcode == OP_CHUNK:
            raw = mm[pos : pos + 9 + length]
            try:
                records = _chunk_records(raw)
                seen = _chunk_contents(records, schemas, raw_channels, counts)
            except Exception as err:  # ZstdError, a CRC, struct.error, ...
                detail = str(err) or type(err).__name__
                raise LogError(
                    f"{name}: the chunk at byte {pos} is damaged ({detail}); {_RECOVER}"
                ) from err
            t0, t1 = _U64.unpack_from(mm, pos + 9)[0], _U64.unpack_from(mm, pos + 17)[0]
            if seen:
                start_ns, end_ns = min(start_ns, t0), max(end_ns, t1)
            chunks.add(t0, t1, pos, 9 + length, frozenset(seen))
        elif opcode in (OP_SCHEMA, OP_CHANNEL):
            _chunk_contents(mm[pos : pos + 9 + length], schemas, raw_channels, counts)
        elif opcode == OP_ATTACHMENT:
            att = _attachment(mm, pos)
            attachments[att.name] = att
        elif opcode == OP_METADATA:
            c = _Cursor(mm, pos + 9)
            meta_name = c.text()
            map_end = c.u32() + c.pos
            pairs = {}
            while c.pos < map_end:
                key = c.text()
                pairs[key] = c.text()
            metadata[meta_name] = pairs
        pos += 9 + length
    channels = {cid: (topic, schemas.get(sid, "")) for cid, (topic, sid) in raw_channels.items()}
    total = sum(counts.values())
    summary = Summary(
        channels,
        chunks.build(),
        total,
        start_ns if total else 0,
        end_ns if total else 0,
        counts,
        attachments,
        metadata,
    )
    return summary, Truncation(pos, size, len(chunks))


def _chunk_contents(
    records: bytes | bytearray,
    schemas: dict[int, str],
    channels: dict[int, tuple[str, int]],
    counts: dict[int, int],
) -> set[int]:
    """Schemas and channels defined in `records`, messages counted per channel; the
    channel ids that have messages here."""
    seen: set[int] = set()
    pos, n = 0, len(records)
    while pos < n:
        opcode, length = _RECORD.unpack_from(records, pos)
        if pos + 9 + length > n:
            raise LogError("a record runs past the end of its chunk")
        if opcode == OP_MESSAGE:
            (cid,) = _U16.unpack_from(records, pos + 9)
            counts[cid] = counts.get(cid, 0) + 1
            seen.add(cid)
        elif opcode == OP_SCHEMA:
            c = _Cursor(records, pos + 9)
            sid = c.u16()
            schemas[sid] = c.text()
        elif opcode == OP_CHANNEL:
            c = _Cursor(records, pos + 9)
            cid, sid = c.u16(), c.u16()
            channels[cid] = (c.text(), sid)
        pos += 9 + length
    return seen


def _linear(
    mm: mmap.mmap,
    data_end: int,
    chunks: ChunkTableBuilder | None,
    attachments: list[int],
    metadata: list[int],
) -> None:
    """Chunks (into `chunks`, unless None), attachments and metadata of the data section,
    by walking its records."""
    pos = len(MAGIC)
    seen_attachments, seen_metadata = set(attachments), set(metadata)
    while pos < data_end:
        opcode, length = _RECORD.unpack_from(mm, pos)
        if opcode == OP_CHUNK and chunks is not None:
            t0, t1 = _U64.unpack_from(mm, pos + 9)[0], _U64.unpack_from(mm, pos + 17)[0]
            chunks.add(t0, t1, pos, 9 + length, frozenset())
        elif opcode == OP_ATTACHMENT and pos not in seen_attachments:
            attachments.append(pos)
        elif opcode == OP_METADATA and pos not in seen_metadata:
            metadata.append(pos)
        pos += 9 + length


def open_mapped(path: str | os.PathLike[str]) -> mmap.mmap:
    """The file mapped read-only; LogError if it cannot be opened."""
    try:
        with open(path, "rb") as f:
            if os.fstat(f.fileno()).st_size == 0:
                raise LogError(f"{path} is empty")
            return mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except OSError as err:
        raise LogError(f"cannot open {path}: {err.strerror or err}") from err


class Payloads(Sequence[memoryview]):
    """The payloads of one channel's messages in a chunk, each a view into the chunk's
    decompressed records made only when asked for: a reader that takes a channel's bytes
    in numpy passes (`bounds`) builds no Python object a message. Holding it holds a view
    of the chunk's buffer, so `RecordBuffers` never reuses that buffer under it."""

    __slots__ = ("_ends", "_starts", "_view")

    def __init__(self, view: memoryview, starts: np.ndarray, ends: np.ndarray) -> None:
        self._view, self._starts, self._ends = view, starts, ends

    def bounds(self) -> tuple[memoryview, np.ndarray, np.ndarray]:
        """The chunk's records and where each payload starts and ends in them (int64)."""
        return self._view, self._starts, self._ends

    def __len__(self) -> int:
        return len(self._starts)

    @overload
    def __getitem__(self, i: int) -> memoryview: ...

    @overload
    def __getitem__(self, i: slice) -> list[memoryview]: ...

    def __getitem__(self, i: int | slice) -> memoryview | list[memoryview]:
        if isinstance(i, slice):
            return list(self)[i]
        return self._view[int(self._starts[i]) : int(self._ends[i])]

    def __iter__(self) -> Iterator[memoryview]:
        view = self._view
        starts, ends = self._starts.tolist(), self._ends.tolist()
        return iter([view[a:b] for a, b in zip(starts, ends, strict=True)])


class ChannelSlice(NamedTuple):
    """The messages of one channel in one chunk, in file order."""

    times: list[int]  # log time, ns
    payloads: Sequence[memoryview]  # views into the chunk's decompressed records
    offsets: list[int]  # of each message record in the chunk (the file order)


ChunkMessages = dict[int, ChannelSlice]


def select_chunks(
    summary: Summary, channel_ids: set[int], start_ns: int | None, end_ns: int | None
) -> np.ndarray:
    """The rows of `summary.chunks` (int64) that `scan_chunks` visits for these channels
    and times, in its order."""
    return summary.chunks.select(channel_ids, start_ns, end_ns)


def scan_chunks(
    mm: mmap.mmap,
    summary: Summary,
    channel_ids: set[int],
    start_ns: int | None = None,
    end_ns: int | None = None,
    name: str = "the log",
    check_crc: bool = True,
) -> Iterator[ChunkMessages]:
    """Per chunk, in file order: channel id -> (log times ns, payloads) of the messages of
    `channel_ids` with start_ns <= log time < end_ns, in the chunk's order.

    A damaged chunk (it does not decompress, its CRC fails, or its records do not parse) is
    a LogError naming the file `name`."""
    lo = start_ns if start_ns is not None else 0
    hi = end_ns if end_ns is not None else 1 << 64
    table = summary.chunks
    rows = select_chunks(summary, channel_ids, start_ns, end_ns)
    buffers = RecordBuffers()

    def decompress(ref: ChunkRef) -> bytes | bytearray:
        raw = mm[ref.offset : ref.offset + ref.length]
        if raw[0] != OP_CHUNK:
            raise LogError(f"no chunk record at offset {ref.offset}")
        if not check_crc:  # no CRC to check over the whole: what the wanted records need
            at = _index_of_few(mm, ref, channel_ids)
            if at is not None:
                return _chunk_prefix(raw, _last_offset(mm, at))
        return _chunk_records(raw, check_crc, buffers)

    # decompressed here, not a chunk ahead on a thread: the thread needs the GIL back after
    # each zstd and CRC call, and while this thread runs Python it waits up to the switch
    # interval (5 ms) each time; measured, a prefetching reader was 15-25 % slower (info,
    # compare, check, replay), and the thread alone took 20x longer beside a busy one
    maps = _MapPages(mm)
    try:
        for k in range(len(rows)):
            # its message index offsets read from its ChunkIndex record, in the summary
            ref, map_at = table.visit(int(rows[k]))
            maps.read(map_at, map_at + len(ref.index_map))
            try:
                records = decompress(ref)
                messages = _messages(mm, ref, records, channel_ids, lo, hi)
                buffers.give(records)
            except Exception as err:  # ZstdError, LZ4 RuntimeError, struct.error, ...
                detail = str(err) or type(err).__name__
                raise LogError(
                    f"{name}: the chunk at byte {ref.offset} is damaged ({detail}); {_RECOVER}"
                ) from err
            del records
            yield messages
            # the chunk and its message indexes, which follow it
            end = max([ref.offset + ref.length, *ref.index_offsets.values()])
            _release(mm, ref.offset, end)
    finally:
        maps.done()


class _MapPages:
    """The summary pages a scan maps again as it reads each chunk's message index offsets
    from its ChunkIndex record, released a MiB at a time (not a second madvise a chunk) and
    all once the scan ends: the summary of an hour of stereo is 12 MB, which the reader's
    resident set would otherwise regain."""

    STEP = 1 << 20

    def __init__(self, mm: mmap.mmap) -> None:
        self._mm = mm
        self._lo = self._hi = -1

    def read(self, start: int, end: int) -> None:
        """A visit reads [start, end) of the file (nothing when empty)."""
        if end <= start:
            return
        if self._lo < 0:
            self._lo, self._hi = start, end
        self._hi = max(self._hi, end)
        if self._hi - self._lo >= self.STEP:
            _release(self._mm, self._lo, self._hi)
            self._lo = -1

    def done(self) -> None:
        """The scan is over (or abandoned): the pages read since the last release, and
        those a fault mapped after them, to the end of the file."""
        if self._lo >= 0:
            # a generator abandoned may be closed after its file (a ValueError then)
            with contextlib.suppress(ValueError):
                _release(self._mm, self._lo, len(self._mm))
            self._lo = -1


_PAGE = mmap.PAGESIZE
# a page fault maps the cached pages around it too (Linux's fault-around, 64 KiB): a pass
# that reads a few chunks out of many (compare's plan pass) would keep its neighbours'
_FAULT_AROUND = 64 * 1024
# and a page of a large folio (ext4, Linux 6: up to a PMD, 2 MiB) maps the whole folio,
# pages behind the window included: a chunk's fault re-mapped the chunks read before it,
# and their pages piled up (6 MB of a 30-minute flight's info, 3 MB more than 5 minutes')
_LARGE_FOLIO = 2 * 1024 * 1024


def _release(mm: mmap.mmap, start: int, end: int) -> None:
    """Drop the pages of a chunk read from this process's resident set, and those the
    faults mapped around it: the file stays in the page cache, but a long flight's
    mapping no longer grows the reader's memory (RSS) with every chunk read. A no-op
    where madvise is missing."""
    start, end = max(0, start - _LARGE_FOLIO), min(len(mm), end + _FAULT_AROUND)
    lo = start - start % _PAGE
    hi = end - end % _PAGE if end < len(mm) else end
    if hi > lo and hasattr(mm, "madvise") and hasattr(mmap, "MADV_DONTNEED"):
        with contextlib.suppress(OSError, ValueError):
            mm.madvise(mmap.MADV_DONTNEED, lo, hi - lo)


def _index_of_few(mm: mmap.mmap, ref: ChunkRef, channel_ids: set[int]) -> dict[int, int] | None:
    """The MessageIndex offsets of the wanted channels of a chunk when they are read
    through them (a few channels out of many), else None (a walk over its records)."""
    wanted = channel_ids & ref.channels
    # the indexes pay where a few channels are read out of many records; for most of a
    # chunk's channels one walk over its records is faster (replay: 1.5 against 5 ms)
    if wanted and 4 * len(wanted) <= len(ref.channels):
        at = ref.index_offsets
        if all(c in at and mm[at[c]] == OP_MESSAGE_INDEX for c in wanted):
            return {c: at[c] for c in wanted}
    return None


def _last_offset(mm: mmap.mmap, index_at: dict[int, int]) -> int:
    """The offset in the chunk of the last record these MessageIndex records list (-1: none)."""
    last = -1
    for at in index_at.values():
        (n_bytes,) = _U32.unpack_from(mm, at + 9 + 2)
        if n_bytes >= 16:
            pairs = np.frombuffer(mm, dtype="<u8", count=n_bytes // 8, offset=at + 9 + 6)
            last = max(last, int(pairs[1::2].max()))
    return last


def _chunk_prefix(raw: bytes, last_offset: int) -> bytes | bytearray:
    """The decompressed records of a chunk up to the end of the record at `last_offset`,
    no further: the recorder writes a period's telemetry ahead of its camera frames, so a
    pass over the telemetry of a stereo log decompresses ~20 kB of each 1.25 MB chunk."""
    compression, size, _, pos, length = _chunk_head(raw)
    if compression != "zstd" or last_offset < 0:
        if last_offset < 0:
            return b""
        return _decompressor(compression)(raw[pos : pos + length], size)
    import zstandard

    reader = zstandard.ZstdDecompressor().stream_reader(raw[pos : pos + length])
    out = bytearray()

    def fill(n: int) -> None:
        while len(out) < n:
            piece = reader.read(max(n - len(out), 1 << 16))
            if not piece:
                raise LogError("a record runs past the end of its chunk")
            out.extend(piece)

    fill(last_offset + 9)
    (record_length,) = _U64.unpack_from(out, last_offset + 1)
    fill(last_offset + 9 + record_length)
    return out


def _messages(
    mm: mmap.mmap,
    ref: ChunkRef,
    records: bytes | bytearray,
    channel_ids: set[int],
    lo: int,
    hi: int,
) -> ChunkMessages:
    at = _index_of_few(mm, ref, channel_ids)
    if at is not None:
        return _indexed(mm, at, records, set(at), lo, hi)
    found = _walk_by_index(mm, ref, records, channel_ids, lo, hi)
    return found if found is not None else _walk(records, channel_ids, lo, hi)


def _indexed(
    mm: mmap.mmap,
    index_at: dict[int, int],
    records: bytes | bytearray,
    wanted: set[int],
    lo: int,
    hi: int,
) -> ChunkMessages:
    """The messages of `wanted` channels through the chunk's message indexes: numpy reads
    each index's (log time, offset) pairs, so unwanted records are never visited."""
    out: ChunkMessages = {}
    data = np.frombuffer(records, dtype=np.uint8)
    view = memoryview(records)
    # uint64 scalars: beside a Python int, numpy compares through a slow promotion path
    # (~90 us for a ten-element index, 27 channels a chunk)
    bounded = lo > 0 or hi < _U64_END
    lo_u, hi_u = np.uint64(max(lo, 0)), np.uint64(min(hi, _U64_END - 1))
    for cid in wanted:
        at = index_at[cid]
        (n_bytes,) = _U32.unpack_from(mm, at + 9 + 2)
        pairs = np.frombuffer(mm, dtype="<u8", count=n_bytes // 8, offset=at + 9 + 6)
        pairs = pairs.reshape(-1, 2)
        times, offsets = pairs[:, 0], pairs[:, 1].astype(np.int64)
        if bounded:
            keep = (times >= lo_u) & (times < hi_u)
            times, offsets = times[keep], offsets[keep]
        if not len(times):
            continue
        order = np.argsort(offsets, kind="stable")  # file order, as a walk would give
        times, offsets = times[order], offsets[order]
        lengths = data[offsets[:, None] + _LENGTH_BYTES].view("<u8").ravel().astype(np.int64)
        starts = (offsets + 9 + 22).tolist()
        ends = (offsets + 9 + lengths).tolist()
        out[cid] = ChannelSlice(
            [int(t) for t in times.tolist()],
            [view[a:b] for a, b in zip(starts, ends, strict=True)],
            offsets.tolist(),
        )
    return out


def _words(records: bytes | bytearray, dtype: str) -> np.ndarray:
    """The little-endian word of `dtype` that starts at each byte of `records` (overlapping
    views, no copy): one gather reads a field of many records at unaligned offsets."""
    width = np.dtype(dtype).itemsize
    count = max(len(records) - width + 1, 0)
    return np.ndarray((count,), dtype=dtype, buffer=records, strides=(1,))


# the messages a chunk needs for its index to pay: a numpy pass costs ~20 numpy calls a
# chunk, a Python step ~1.5 us a record (a stereo chunk of ~230 records walks as fast)
WALK_BY_INDEX_MIN = 400


def _listed_offsets(
    mm: mmap.mmap | bytes, ref: ChunkRef
) -> tuple[list[int], list[int], np.ndarray] | None:
    """The channels of a chunk, how many messages each, and the offsets of their message
    records as the chunk's MessageIndex records list them, channel after channel (in the
    order of `ref.index_offsets`). None where a MessageIndex record is missing or empty."""
    cids, sizes = [], []
    size = len(mm)
    index_at = ref.index_offsets
    if not index_at or _listed_at_most(mm, index_at) < WALK_BY_INDEX_MIN:
        return None
    for cid, at in index_at.items():
        if at + 15 > size or mm[at] != OP_MESSAGE_INDEX:
            return None
        (n_bytes,) = _U32.unpack_from(mm, at + 9 + 2)
        if n_bytes % 16 or at + 15 + n_bytes > size or not n_bytes:
            return None
        cids.append(cid)
        sizes.append(n_bytes // 16)
    if sum(sizes) < WALK_BY_INDEX_MIN:
        return None
    parts = [
        np.frombuffer(mm, dtype="<u8", count=2 * n, offset=index_at[cid] + 15)[1::2]
        for cid, n in zip(cids, sizes, strict=True)
    ]
    return cids, sizes, np.concatenate(parts)


def _listed_at_most(mm: mmap.mmap | bytes, index_at: dict[int, int]) -> int:
    """How many messages a chunk's MessageIndex records can list at most, from the span
    they lie in (records do not overlap; each is 15 B and 16 B a message): a stereo chunk
    (~230 messages) is told from one that pays for `_walk_by_index` without reading them."""
    first, last = min(index_at.values()), max(index_at.values())
    if last + 9 > len(mm):
        return 0  # `_listed_offsets` would find the last one missing
    (length,) = _U64.unpack_from(mm, last + 1)
    return (last + 9 + length - first - 15 * len(index_at)) // 16


def _walk_by_index(
    mm: mmap.mmap | bytes,
    ref: ChunkRef,
    records: bytes | bytearray,
    channel_ids: set[int],
    lo: int,
    hi: int,
) -> ChunkMessages | None:
    """What `_walk` gives, in a few numpy passes over the whole chunk instead of a Python
    step a record: the chunk's MessageIndex records say where each channel's messages lie,
    and those offsets are only trusted once they chain (each record ends where the next
    listed one starts, or the records between them, walked, are no messages and land on
    it, as from the chunk's start and to its end) and each record names the channel that
    lists it; log times are read from the records themselves. None where they do not: the
    caller walks the chunk (a damaged or foreign index gives the walk's messages, or its
    error)."""
    listed = _listed_offsets(mm, ref)
    if listed is None:
        return None
    channels, sizes, raw_offsets = listed
    n = len(records)
    if int(raw_offsets.max()) + 9 + 22 > n:
        return None
    offsets = raw_offsets.astype(np.int64)  # grouped by channel, as listed
    bounds = np.concatenate([[0], np.cumsum(sizes)])
    labels = np.repeat(np.asarray(channels, dtype=np.uint16), sizes)
    order = np.argsort(offsets, kind="stable")
    chain = offsets[order]
    data = np.frombuffer(records, dtype=np.uint8)
    u64 = _words(records, "<u8")
    lengths = u64[offsets + 1]
    # a body shorter than the message header (22 B) the walk would read past: walk it
    if (
        not bool((data[offsets] == OP_MESSAGE).all())
        or bool((lengths < 22).any())
        or bool((lengths > n).any())
        or not bool((_words(records, "<u2")[offsets + 9] == labels).all())
    ):
        return None
    ends = offsets + 9 + lengths.astype(np.int64)
    chain_ends = ends[order]
    if int(chain_ends[-1]) > n or bool((chain_ends[:-1] > chain[1:]).any()):
        return None
    # what lies between listed messages (schemas, channels) must be records, no message
    gaps = np.flatnonzero(chain_ends[:-1] != chain[1:]).tolist()
    spans = [(0, int(chain[0]))] + [(int(chain_ends[g]), int(chain[g + 1])) for g in gaps]
    spans.append((int(chain_ends[-1]), n))
    for pos, stop in spans:
        while pos < stop:
            if pos + 9 > stop:
                return None
            opcode, length = _RECORD.unpack_from(records, pos)
            if opcode == OP_MESSAGE:
                return None
            pos += 9 + length
        if pos != stop:
            return None
    if lo >= _U64_END:
        return {}
    times = u64[offsets + 9 + 6]
    # file order within each channel (an index in log-time order may list them otherwise)
    steps = np.diff(offsets)
    steps[bounds[1:-1] - 1] = 1  # where one channel's list ends and the next begins
    if bool((steps <= 0).any()):
        within = np.lexsort((offsets, np.repeat(np.arange(len(channels)), sizes)))
        offsets, ends, times = offsets[within], ends[within], times[within]
    keep = None
    # uint64 scalars: beside a Python int numpy compares through a slow promotion path
    if lo > 0:
        keep = times >= np.uint64(lo)
    if hi < _U64_END:
        below = times < np.uint64(max(hi, 0))
        keep = below if keep is None else keep & below
    if keep is not None:
        kept = np.concatenate([[0], np.cumsum(keep)])
        bounds = kept[bounds]
        offsets, ends, times = offsets[keep], ends[keep], times[keep]
    at_list, time_list = offsets.tolist(), times.tolist()
    starts = offsets + 9 + 22
    view = memoryview(records)
    cuts = bounds.tolist()
    found: list[tuple[int, int, ChannelSlice]] = []
    for i, cid in enumerate(channels):
        a, b = cuts[i], cuts[i + 1]
        if a == b or cid not in channel_ids:
            continue
        payloads = Payloads(view, starts[a:b], ends[a:b])
        found.append((at_list[a], cid, ChannelSlice(time_list[a:b], payloads, at_list[a:b])))
    # the walk's dict order: channels by their first message kept in the chunk
    found.sort()
    return {cid: part for _, cid, part in found}


def _walk(records: bytes | bytearray, channel_ids: set[int], lo: int, hi: int) -> ChunkMessages:
    lists: dict[int, tuple[list[int], list[memoryview], list[int]]] = {}
    view = memoryview(records)
    unpack_record = _RECORD.unpack_from
    unpack_message = _MESSAGE.unpack_from
    unpack_head = _MESSAGE_HEAD.unpack_from
    pos, n = 0, len(records)
    # one struct call a record (opcode, length and a message's channel and log time), where
    # a record that long can lie: a stereo chunk walks ~230 records, 36,000 chunks an hour
    last_head = n - _MESSAGE_HEAD.size
    while pos < n:
        if pos <= last_head:
            opcode, length, cid, log_time = unpack_head(records, pos)
        else:
            opcode, length = unpack_record(records, pos)
            if opcode == OP_MESSAGE:
                cid, _, log_time, _ = unpack_message(records, pos + 9)
        body = pos + 9
        if opcode == OP_MESSAGE and cid in channel_ids and lo <= log_time < hi:
            entry = lists.get(cid)
            if entry is None:
                entry = lists[cid] = ([], [], [])
            entry[0].append(log_time)
            entry[1].append(view[body + 22 : body + length])
            entry[2].append(pos)
        pos = body + length
    return {cid: ChannelSlice(*entry) for cid, entry in lists.items()}


def _varint(buf: memoryview, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        b = buf[pos]
        pos += 1
        value |= (b & 0x7F) << shift
        if b < 0x80:
            return value, pos
        shift += 7


def proto_fields(buf: memoryview) -> dict[int, int | memoryview]:
    """Top-level fields of a protobuf message: number -> varint or fixed value, or a view of
    the bytes of a length-delimited one (last occurrence wins). Images are read this way so
    their pixels are not copied by a full parse."""
    out: dict[int, int | memoryview] = {}
    pos, n = 0, len(buf)
    while pos < n:
        key, pos = _varint(buf, pos)
        number, wire = key >> 3, key & 7
        if wire == 0:
            out[number], pos = _varint(buf, pos)
        elif wire == 1:
            out[number] = int.from_bytes(buf[pos : pos + 8], "little")
            pos += 8
        elif wire == 2:
            length, pos = _varint(buf, pos)
            out[number] = buf[pos : pos + length]
            pos += length
        elif wire == 5:
            out[number] = int.from_bytes(buf[pos : pos + 4], "little")
            pos += 4
        else:
            raise LogError(f"unsupported protobuf wire type {wire}")
    return out
