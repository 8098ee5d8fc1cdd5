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
        self._chunk = bytearray()
        self._chunk_msgs = 0
        self._chunk_start_ns = 0
        self._chunk_end_ns = 0
        self._chunk_opened_ns: int | None = None
        self._index_times: dict[int, array[int]] = {}
        self._index_offsets: dict[int, array[int]] = {}
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        # what the chunks written took in the file (record, message indexes) and before
        # compression: the ratio that tells what the chunk in progress will add
        self._chunks_file_bytes = 0
        self._chunks_raw_bytes = 0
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
        """Bytes of the chunk in progress, before compression."""
        return len(self._chunk)

    def file_bytes_per_raw_byte(self) -> float:
        """What a chunk byte before compression has cost in the file so far (compressed, plus
        its message indexes); 1.0 before the first chunk."""
        if self._chunks_raw_bytes == 0:
            return 1.0
        return self._chunks_file_bytes / self._chunks_raw_bytes

    @property
    def messages_added(self) -> int:
        """Messages added so far: in closed chunks and in the chunk in progress."""
        return self.message_count + self._chunk_msgs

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
        self._chunk.clear()
        self._chunk_msgs = 0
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
        self._chunk += rb.end()
        return schema.id

    def add_channel(
        self,
        topic: str,
        schema_id: int,
        encoding: str = "protobuf",
        metadata: dict[str, str] | None = None,
    ) -> int:
        """Register a channel on `topic`; returns its id."""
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
        self._index_times[channel.id] = array("Q")
        self._index_offsets[channel.id] = array("Q")
        rb = RecordBuilder()
        channel.write(rb)
        self._chunk += rb.end()
        return channel.id

    # -- data ------------------------------------------------------------------------

    def add_message(
        self, channel_id: int, log_time_ns: int, data: bytes, publish_time_ns: int = -1
    ) -> None:
        """Append one message (times in ns) to the chunk in progress."""
        if self.failed is not None:
            raise self.failed
        if self._chunk_msgs == 0:
            self._chunk_start_ns = self._chunk_end_ns = log_time_ns
        elif log_time_ns < self._chunk_start_ns:
            self._chunk_start_ns = log_time_ns
        elif log_time_ns > self._chunk_end_ns:
            self._chunk_end_ns = log_time_ns
        chunk = self._chunk
        self._index_times[channel_id].append(log_time_ns)
        self._index_offsets[channel_id].append(len(chunk))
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
        self._chunk_msgs += 1
        if len(chunk) >= self.policy.max_bytes or (
            self._chunk_end_ns - self._chunk_start_ns >= self.policy.max_age_ns
        ):
            self.flush()

    def add_messages(self, messages: list[tuple[int, int, bytes]]) -> None:
        """Append many (channel id, log time ns, data) messages; the same as
        `add_message` for each, in one loop (the recorder's hot path)."""
        if self.failed is not None:
            raise self.failed
        pack = _MESSAGE_HEAD.pack
        index_times = self._index_times
        index_offsets = self._index_offsets
        counts = self._counts
        max_bytes = self.policy.max_bytes
        max_age = self.policy.max_age_ns
        chunk = self._chunk
        n = self._chunk_msgs
        start, end = self._chunk_start_ns, self._chunk_end_ns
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
                self._chunk_msgs, self._chunk_start_ns, self._chunk_end_ns = n, start, end
                self.flush()
                chunk = self._chunk
                n = 0
        self._chunk_msgs, self._chunk_start_ns, self._chunk_end_ns = n, start, end

    def tick(self, now_ns: int) -> None:
        """Close the chunk in progress if it has been open `max_age_ns` on the caller's clock."""
        if self._chunk_msgs == 0:
            self._chunk_opened_ns = None
            return
        if self._chunk_opened_ns is None:
            self._chunk_opened_ns = now_ns
        elif now_ns - self._chunk_opened_ns >= self.policy.max_age_ns:
            self.flush()

    def flush(self) -> None:
        """Write the chunk in progress and its message indexes, then flush and fsync."""
        self._chunk_opened_ns = None
        if self._chunk_msgs == 0:
            return
        raw = bytes(self._chunk)
        data = self._compress(raw)
        if self._compression and len(data) >= len(raw):
            data, compression = raw, ""  # incompressible (image payloads)
        else:
            compression = self._compression
        chunk = Chunk(
            compression=compression,
            data=data,
            message_start_time=self._chunk_start_ns,
            message_end_time=self._chunk_end_ns,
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
        for cid, times in self._index_times.items():
            if not times:
                continue
            offsets[cid] = index_start + len(index)
            chunk_counts[cid] = len(times)
            pairs = array("Q", bytes(16 * len(times)))
            pairs[0::2] = times
            pairs[1::2] = self._index_offsets[cid]
            body = pairs.tobytes()
            index += struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 2 + 4 + len(body), cid, len(body))
            index += body
        self._write(chunk_bytes)
        self._write(index)
        self._chunks_file_bytes += len(chunk_bytes) + len(index)
        self._chunks_raw_bytes += len(raw)
        for cid, n in chunk_counts.items():
            self._disk_counts[cid] += n
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=self._chunk_start_ns,
                message_end_time=self._chunk_end_ns,
                chunk_start_offset=chunk_start,
                chunk_length=len(chunk_bytes),
                message_index_offsets=offsets,
                message_index_length=len(index),
                compression=compression,
                compressed_size=len(data),
                uncompressed_size=len(raw),
            )
        )
        if self.message_count == 0 or self._chunk_start_ns < self.start_ns:
            self.start_ns = self._chunk_start_ns
        self.end_ns = max(self.end_ns, self._chunk_end_ns)
        self.message_count += self._chunk_msgs
        self._chunk = bytearray()
        self._chunk_msgs = 0
        for cid in self._index_times:
            self._index_times[cid] = array("Q")
            self._index_offsets[cid] = array("Q")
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
