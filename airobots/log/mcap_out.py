"""A chunked MCAP writer built for sustained rates and for crashes.

The `mcap` library's writer tops out near 300k messages a second in pure
Python and only fsyncs when told. This one packs message records with one
precompiled struct into a bytearray, keeps message indexes as flat lists, and
closes a chunk (then flushes and fsyncs) when it is big enough or old enough,
so a SIGKILL loses at most the chunk in progress. Everything but the message
hot path is serialized by the `mcap` library's own record classes, so the file
layout is the reference one.

On a full disk (ENOSPC) it truncates the file back to the end of the last
complete chunk, tries to write the summary there, and raises `LogError`; what
was written stays readable.
"""

from __future__ import annotations

import errno
import os
import struct
from array import array
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Any

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from airobots import __version__
from airobots.errors import LogError
from airobots.log.fast_crc import crc32

MAGIC = b"\x89MCAP0\r\n"
PROFILE = ""
LIBRARY = f"airobots/{__version__}"

_MESSAGE_HEAD = struct.Struct("<BQHIQQ")  # opcode, record length, channel, sequence, times
_MESSAGE_FIXED = 2 + 4 + 8 + 8
COMPRESSIONS = ("zstd", "lz4", "none")


@dataclass(frozen=True)
class ChunkPolicy:
    """When to close a chunk: whichever of size or age comes first.

    `max_age_ns` is measured on the log times of the messages in the chunk and,
    through `McapSink.tick`, on the caller's clock, so an idle recorder still
    flushes what it holds.
    """

    max_bytes: int = 1 << 20
    max_age_ns: int = 500_000_000
    fsync: bool = True


class _ChunkBuilder:
    """One chunk in progress: its records, its message indexes, its time span. A sink
    keeps two (`McapSink.add_channel(bulk=...)`), so bulk payloads (camera frames) sit in
    chunks of their own and a reader that wants the telemetry skips them unread."""

    __slots__ = (
        "end_ns",
        "file_bytes",
        "index_offsets",
        "index_times",
        "msgs",
        "opened_ns",
        "raw_bytes",
        "records",
        "start_ns",
    )

    def __init__(self) -> None:
        self.records = bytearray()
        self.msgs = 0
        self.start_ns = 0
        self.end_ns = 0
        self.opened_ns: int | None = None  # on the caller's clock (`McapSink.tick`)
        self.index_times: dict[int, array[int]] = {}
        self.index_offsets: dict[int, array[int]] = {}
        # what its closed chunks took in the file (record, message indexes) and before
        # compression: the ratio that tells what the chunk in progress will add
        self.file_bytes = 0
        self.raw_bytes = 0

    def ratio(self, default: float) -> float:
        return self.file_bytes / self.raw_bytes if self.raw_bytes else default


def _compressor(name: str) -> Callable[[bytes], bytes]:
    if name == "zstd":
        import zstandard

        cctx = zstandard.ZstdCompressor(level=1)
        return cctx.compress
    if name == "lz4":
        import lz4.frame

        return lz4.frame.compress
    if name == "none":
        return bytes
    raise LogError(f"compression must be one of {', '.join(COMPRESSIONS)}, got {name!r}")


class McapSink:
    """Writes one MCAP file: schemas, channels, messages, metadata, attachments.

    Times are integer ns. Schemas and channels are written into the chunk in
    progress (as the reference writer does) and repeated in the summary.

    A channel added with `bulk=True` (camera frames, IMAGE fragments) has its messages
    in chunks of their own, built beside the others and each closed by the same size and
    age policy: a chunk of telemetry then holds no frame, and a reader that wants no
    frames skips the bulk chunks by their index without decompressing them. The two
    kinds of chunk overlap in time; each channel's messages stay in time order.
    """

    def __init__(
        self,
        path: str | os.PathLike[str] | None = None,
        *,
        stream: IO[bytes] | None = None,
        compression: str = "zstd",
        policy: ChunkPolicy | None = None,
    ) -> None:
        if (path is None) == (stream is None):
            raise ValueError("give exactly one of path or stream")
        self.path = os.fspath(path) if path is not None else None
        self._own_stream = stream is None
        self._stream: IO[bytes] = open(self.path, "wb") if stream is None else stream  # type: ignore[arg-type]  # noqa: SIM115
        self._compress = _compressor(compression)
        self._compression = "" if compression == "none" else compression
        self.policy = policy or ChunkPolicy()
        self._offset = 0
        self._good_offset = 0  # end of the last complete record group on disk
        self._main = _ChunkBuilder()
        self._bulk = _ChunkBuilder()  # the bulk channels' chunks
        self._builders = (self._main, self._bulk)
        self._bulk_ids: set[int] = set()
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._counts: dict[int, int] = {}  # sequence numbers, chunk in progress included
        self._disk_counts: dict[int, int] = {}
        self.message_count = 0
        self.start_ns = 0
        self.end_ns = 0
        self.closed = False
        self.failed: LogError | None = None
        self._write(MAGIC)
        rb = RecordBuilder()
        Header(PROFILE, LIBRARY).write(rb)
        self._write(rb.end())
        self._commit()

    # -- low level -----------------------------------------------------------------

    @property
    def bytes_written(self) -> int:
        """Bytes handed to the file so far (the chunk in progress excluded)."""
        return self._offset

    @property
    def pending_bytes(self) -> int:
        """Bytes of the chunks in progress, before compression."""
        return len(self._main.records) + len(self._bulk.records)

    def file_bytes_per_raw_byte(self) -> float:
        """What a chunk byte before compression has cost in the file so far (compressed, plus
        its message indexes); 1.0 before the first chunk."""
        raw = self._main.raw_bytes + self._bulk.raw_bytes
        if raw == 0:
            return 1.0
        return (self._main.file_bytes + self._bulk.file_bytes) / raw

    def pending_file_bytes(self) -> float:
        """About what closing the chunks in progress would add to the file: each at the
        ratio its kind of chunk has had (frames hardly compress, telemetry does)."""
        whole = self.file_bytes_per_raw_byte()
        return sum(b.ratio(whole) * len(b.records) for b in self._builders)

    @property
    def messages_added(self) -> int:
        """Messages added so far: in closed chunks and in the chunks in progress."""
        return self.message_count + self._main.msgs + self._bulk.msgs

    def summary_size(self) -> int:
        """Bytes that closing now would add after the data (summary, footer; schemas
        are repeated there, so it is tens of kB)."""
        return len(self._summary_bytes())

    def _write(self, data: bytes | bytearray | memoryview) -> None:
        if self.failed is not None:
            raise self.failed
        try:
            self._stream.write(data)
        except OSError as err:
            self._fail(err)
        self._offset += len(data)

    def _commit(self) -> None:
        """Flush and fsync; what is on disk now is a readable prefix."""
        try:
            self._stream.flush()
            if self.policy.fsync and hasattr(self._stream, "fileno"):
                try:
                    os.fsync(self._stream.fileno())
                except (OSError, ValueError) as err:
                    if isinstance(err, OSError) and err.errno == errno.ENOSPC:
                        raise
        except OSError as err:
            self._fail(err)
        self._good_offset = self._offset

    def _fail(self, err: OSError) -> None:
        if err.errno != errno.ENOSPC:
            raise LogError(f"cannot write {self.path or 'log'}: {err.strerror or err}") from err
        saved = self._rollback_and_seal()
        where = self.path or "the log"
        if self._good_offset == 0:  # the header did not fit: there is nothing to recover
            self.failed = LogError(f"disk full: cannot start {where}; nothing was recorded")
            raise self.failed from err
        self.failed = LogError(
            f"disk full: recording stopped; {where} keeps {self._good_offset} bytes "
            f"({'indexed' if saved else 'run `airobots recover` to index it'})"
        )
        raise self.failed from err

    def _rollback_and_seal(self) -> bool:
        """Cut the file back to its last complete chunk and try to close it properly."""
        try:
            self._stream.seek(self._good_offset)
            self._stream.truncate(self._good_offset)
        except (OSError, ValueError):
            return False
        self._offset = self._good_offset
        for b in self._builders:
            b.records.clear()
            b.msgs = 0
        try:
            tail = self._summary_bytes()
            self._stream.write(tail)
            self._stream.flush()
            return True
        except OSError:
            try:
                self._stream.seek(self._good_offset)
                self._stream.truncate(self._good_offset)
            except (OSError, ValueError):
                pass
            return False
        finally:
            self.closed = True

    # -- registration ----------------------------------------------------------------

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; returns its id."""
        schema = Schema(id=len(self._schemas) + 1, data=data, encoding=encoding, name=name)
        self._schemas[schema.id] = schema
        rb = RecordBuilder()
        schema.write(rb)
        self._main.records += rb.end()
        return schema.id

    def add_channel(
        self,
        topic: str,
        schema_id: int,
        encoding: str = "protobuf",
        metadata: dict[str, str] | None = None,
        bulk: bool = False,
    ) -> int:
        """Register a channel on `topic`; returns its id. `bulk`: its messages go in chunks
        of their own (large payloads: camera frames, IMAGE fragments)."""
        channel = Channel(
            id=len(self._channels) + 1,
            topic=topic,
            message_encoding=encoding,
            schema_id=schema_id,
            metadata=dict(metadata or {}),
        )
        self._channels[channel.id] = channel
        self._counts[channel.id] = 0
        self._disk_counts[channel.id] = 0
        builder = self._bulk if bulk else self._main
        builder.index_times[channel.id] = array("Q")
        builder.index_offsets[channel.id] = array("Q")
        rb = RecordBuilder()
        if bulk:
            # its schema again in its own chunks, so that a linear reader (recover) meets
            # both before its messages, whichever kind of chunk lands first
            self._bulk_ids.add(channel.id)
            if schema_id in self._schemas:
                self._schemas[schema_id].write(rb)
        channel.write(rb)
        builder.records += rb.end()
        return channel.id

    # -- data ------------------------------------------------------------------------

    def add_message(
        self, channel_id: int, log_time_ns: int, data: bytes, publish_time_ns: int = -1
    ) -> None:
        """Append one message (times in ns) to the chunk in progress."""
        if self.failed is not None:
            raise self.failed
        b = self._bulk if channel_id in self._bulk_ids else self._main
        if b.msgs == 0:
            b.start_ns = b.end_ns = log_time_ns
        elif log_time_ns < b.start_ns:
            b.start_ns = log_time_ns
        elif log_time_ns > b.end_ns:
            b.end_ns = log_time_ns
        chunk = b.records
        b.index_times[channel_id].append(log_time_ns)
        b.index_offsets[channel_id].append(len(chunk))
        seq = self._counts[channel_id]
        self._counts[channel_id] = seq + 1
        chunk += _MESSAGE_HEAD.pack(
            5,
            _MESSAGE_FIXED + len(data),
            channel_id,
            seq & 0xFFFFFFFF,
            log_time_ns,
            log_time_ns if publish_time_ns < 0 else publish_time_ns,
        )
        chunk += data
        b.msgs += 1
        if len(chunk) >= self.policy.max_bytes or (b.end_ns - b.start_ns >= self.policy.max_age_ns):
            self._close_chunk(b)

    def add_messages(self, messages: list[tuple[int, int, bytes]]) -> None:
        """Append many (channel id, log time ns, data) messages; the same as
        `add_message` for each, in one loop (the recorder's hot path)."""
        if self.failed is not None:
            raise self.failed
        bulk_ids = self._bulk_ids
        if bulk_ids and messages:
            bulk = [m for m in messages if m[0] in bulk_ids]
            if bulk:
                if len(bulk) < len(messages):
                    self._add_to(self._main, [m for m in messages if m[0] not in bulk_ids])
                self._add_to(self._bulk, bulk)
                return
        self._add_to(self._main, messages)

    def _add_to(self, b: _ChunkBuilder, messages: list[tuple[int, int, bytes]]) -> None:
        """`add_messages` into one kind of chunk."""
        pack = _MESSAGE_HEAD.pack
        index_times = b.index_times
        index_offsets = b.index_offsets
        counts = self._counts
        max_bytes = self.policy.max_bytes
        max_age = self.policy.max_age_ns
        chunk = b.records
        n = b.msgs
        start, end = b.start_ns, b.end_ns
        for cid, t, data in messages:
            if n == 0:
                start = end = t
            elif t < start:
                start = t
            elif t > end:
                end = t
            index_times[cid].append(t)
            index_offsets[cid].append(len(chunk))
            seq = counts[cid]
            counts[cid] = seq + 1
            chunk += pack(5, _MESSAGE_FIXED + len(data), cid, seq & 0xFFFFFFFF, t, t)
            chunk += data
            n += 1
            if len(chunk) >= max_bytes or end - start >= max_age:
                b.msgs, b.start_ns, b.end_ns = n, start, end
                self._close_chunk(b)
                chunk = b.records
                n = 0
        b.msgs, b.start_ns, b.end_ns = n, start, end

    def tick(self, now_ns: int) -> None:
        """Close a chunk in progress that has been open `max_age_ns` on the caller's clock."""
        for b in self._builders:
            if b.msgs == 0:
                b.opened_ns = None
            elif b.opened_ns is None:
                b.opened_ns = now_ns
            elif now_ns - b.opened_ns >= self.policy.max_age_ns:
                self._close_chunk(b)

    def flush(self) -> None:
        """Write the chunks in progress and their message indexes (the earlier first), then
        flush and fsync."""
        for b in sorted(self._builders, key=lambda b: b.start_ns):
            self._close_chunk(b)

    def _close_chunk(self, b: _ChunkBuilder) -> None:
        """Write one chunk in progress and its message indexes, then flush and fsync."""
        b.opened_ns = None
        if b.msgs == 0:
            return
        raw = bytes(b.records)
        data = self._compress(raw)
        if self._compression and len(data) >= len(raw):
            data, compression = raw, ""  # incompressible (image payloads)
        else:
            compression = self._compression
        chunk = Chunk(
            compression=compression,
            data=data,
            message_start_time=b.start_ns,
            message_end_time=b.end_ns,
            uncompressed_crc=crc32(raw),
            uncompressed_size=len(raw),
        )
        rb = RecordBuilder()
        chunk.write(rb)
        chunk_bytes = rb.end()
        chunk_start = self._offset
        index = bytearray()
        offsets: dict[int, int] = {}
        chunk_counts: dict[int, int] = {}
        index_start = chunk_start + len(chunk_bytes)
        for cid, times in b.index_times.items():
            if not times:
                continue
            offsets[cid] = index_start + len(index)
            chunk_counts[cid] = len(times)
            pairs = array("Q", bytes(16 * len(times)))
            pairs[0::2] = times
            pairs[1::2] = b.index_offsets[cid]
            body = pairs.tobytes()
            index += struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid, len(body))
            index += body
        self._write(chunk_bytes)
        self._write(index)
        b.file_bytes += len(chunk_bytes) + len(index)
        b.raw_bytes += len(raw)
        for cid, n in chunk_counts.items():
            self._disk_counts[cid] += n
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=b.start_ns,
                message_end_time=b.end_ns,
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk_bytes),
                message_index_offsets=offsets,
                message_index_length=len(index),
                compression=compression,
                compressed_size=len(data),
                uncompressed_size=len(raw),
            )
        )
        if self.message_count == 0 or b.start_ns < self.start_ns:
            self.start_ns = b.start_ns
        self.end_ns = max(self.end_ns, b.end_ns)
        self.message_count += b.msgs
        b.records = bytearray()
        b.msgs = 0
        for cid in b.index_times:
            b.index_times[cid] = array("Q")
            b.index_offsets[cid] = array("Q")
        self._commit()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Write a metadata record (outside chunks, indexed)."""
        self.flush()
        rb = RecordBuilder()
        Metadata(name=name, metadata=dict(data)).write(rb)
        blob = rb.end()
        self._metadata_indexes.append(
            MetadataIndex(offset=self._offset, length=len(blob), name=name)
        )
        self._write(blob)
        self._commit()

    def add_attachment(
        self, name: str, media_type: str, data: bytes, log_time_ns: int, create_time_ns: int = 0
    ) -> None:
        """Write an attachment record (outside chunks, indexed)."""
        self.flush()
        rb = RecordBuilder()
        Attachment(
            create_time=create_time_ns,
            log_time=log_time_ns,
            name=name,
            media_type=media_type,
            data=data,
        ).write(rb)
        blob = rb.end()
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=self._offset,
                length=len(blob),
                log_time=log_time_ns,
                create_time=create_time_ns,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )
        self._write(blob)
        self._commit()

    def topic_counts(self) -> dict[str, int]:
        """Messages added so far, per topic."""
        out: dict[str, int] = {}
        for cid, n in self._counts.items():
            topic = self._channels[cid].topic
            out[topic] = out.get(topic, 0) + n
        return out

    # -- closing ---------------------------------------------------------------------

    def _summary_bytes(self) -> bytes:
        """DataEnd, summary section, footer and magic, for a file ending at `self._offset`."""
        rb = RecordBuilder()
        DataEnd(0).write(rb)
        data_end = rb.end()
        summary_start = self._offset + len(data_end)
        sb = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode: Opcode, records: list[Any]) -> None:
            start = sb.count
            for rec in records:
                rec.write(sb)
            groups.append(SummaryOffset(opcode, summary_start + start, sb.count - start))

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        counts = dict(self._disk_counts)
        stats = Statistics(
            attachment_count=len(self._attachment_indexes),
            channel_count=len(self._channels),
            channel_message_counts=counts,
            chunk_count=len(self._chunk_indexes),
            message_count=self.message_count,
            message_end_time=self.end_ns,
            message_start_time=self.start_ns,
            metadata_count=len(self._metadata_indexes),
            schema_count=len(self._schemas),
        )
        group(Opcode.STATISTICS, [stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        summary_offset_start = summary_start + sb.count
        for g in groups:
            g.write(sb)
        summary = sb.end()
        crc = crc32(summary)
        crc = crc32(
            struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc
        )
        fb = RecordBuilder()
        Footer(
            summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc
        ).write(fb)
        return data_end + summary + fb.end() + MAGIC

    def close(self) -> None:
        """Flush the last chunk, write the summary and footer, close the file."""
        if self.closed:
            return
        try:
            self.flush()
            self._write(self._summary_bytes())
            self._commit()
        finally:
            self.closed = True
            if self._own_stream:
                self._stream.close()

    def abandon(self) -> None:
        """Close the file without a summary (after a failure)."""
        self.closed = True
        if self._own_stream:
            self._stream.close()
