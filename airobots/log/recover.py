"""Rebuild a complete, indexed MCAP file from a truncated or damaged one.

The broken file is read record by record from the start (the `mcap` stream
reader, chunk CRCs checked) up to the first record that is cut off or fails
its CRC; everything before it is written again with a fresh summary. The
report says what was kept and what was lost.
"""

from __future__ import annotations

import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from airobots.errors import LogError
from airobots.log import layout
from airobots.log.mcap_out import MAGIC, ChunkPolicy, McapSink


@dataclass
class RecoverReport:
    """What `recover` kept and lost. Times in ns, sizes in bytes."""

    source_bytes: int = 0
    good_bytes: int = 0  # prefix of the source that was readable
    complete: bool = False  # the source had its footer: nothing was lost
    messages: int = 0
    chunks: int = 0
    metadata: int = 0
    attachments: int = 0
    by_topic: dict[str, int] = field(default_factory=dict)
    first_ns: int | None = None
    last_ns: int | None = None
    lost_chunk_start_ns: int | None = None  # time range of a chunk cut off at the end
    lost_chunk_end_ns: int | None = None
    stopped_by: str = ""

    @property
    def lost_bytes(self) -> int:
        """Bytes of the source after the readable prefix."""
        return self.source_bytes - self.good_bytes

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready report."""
        return {
            "source_bytes": self.source_bytes,
            "good_bytes": self.good_bytes,
            "lost_bytes": self.lost_bytes,
            "complete": self.complete,
            "messages": self.messages,
            "chunks": self.chunks,
            "metadata": self.metadata,
            "attachments": self.attachments,
            "by_topic": dict(self.by_topic),
            "first_ns": self.first_ns,
            "last_ns": self.last_ns,
            "lost_chunk_start_ns": self.lost_chunk_start_ns,
            "lost_chunk_end_ns": self.lost_chunk_end_ns,
            "stopped_by": self.stopped_by,
        }


def _peek_cut_chunk(path: Path, offset: int, report: RecoverReport) -> None:
    """If a chunk record starts at `offset`, note the time range of the messages it held."""
    with open(path, "rb") as f:
        f.seek(offset)
        head = f.read(1 + 8 + 16)
    if len(head) == 25 and head[0] == Opcode.CHUNK:
        start, end = struct.unpack_from("<QQ", head, 9)
        report.lost_chunk_start_ns, report.lost_chunk_end_ns = start, end


_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length


def _first_invalid_record(f: BinaryIO, size: int) -> int | None:
    """Where the first top-level record of opcode 0 starts (zeros where records should be:
    a file extended but never written), walking record heads only; None if there is none
    before the end or a record cut off. The stream reader would skip such records nine
    bytes at a time, for minutes on a large file."""
    pos = len(MAGIC)
    while pos + _RECORD_HEAD.size <= size:
        f.seek(pos)
        opcode, length = _RECORD_HEAD.unpack(f.read(_RECORD_HEAD.size))
        if opcode == 0:
            return pos
        if opcode == Opcode.FOOTER:
            return None
        pos += _RECORD_HEAD.size + length
    return None


class _Upto(io.RawIOBase):
    """A file read up to `end` (bytes): the stream reader stops there as at a cut."""

    def __init__(self, f: BinaryIO, end: int) -> None:
        self.f, self.end = f, end

    def readable(self) -> bool:
        return True

    def readinto(self, buf: Any) -> int:
        n = min(len(buf), self.end - self.f.tell())
        if n <= 0:
            return 0
        data = self.f.read(n)
        buf[: len(data)] = data
        return len(data)

    def tell(self) -> int:
        return self.f.tell()


def recover(
    src: str | os.PathLike[str], dst: str | os.PathLike[str], compression: str = "zstd"
) -> RecoverReport:
    """Copy every readable record of `src` into a new, indexed MCAP file `dst`."""
    src_path, dst_path = Path(src), Path(dst)
    if src_path.resolve() == dst_path.resolve():
        raise LogError("recover writes a new file: give an output path other than the input")
    try:
        size = src_path.stat().st_size
        f = open(src_path, "rb")  # noqa: SIM115
    except OSError as err:
        raise LogError(f"cannot read {src_path}: {err.strerror or err}") from err
    report = RecoverReport(source_bytes=size)
    with f:
        if f.read(len(MAGIC)) != MAGIC:
            raise LogError(f"{src_path} is not an MCAP file (no magic at the start)")
        invalid_at = _first_invalid_record(f, size)
        f.seek(0)
        sink = McapSink(dst_path, compression=compression, policy=ChunkPolicy(fsync=False))
        schema_ids: dict[int, int] = {}
        channel_ids: dict[int, int] = {}
        topics: dict[int, str] = {}
        report.good_bytes = len(MAGIC)

        def add(rec: Schema | Channel | Message) -> None:
            """A schema, channel or message, top-level or from a chunk, into the sink."""
            if isinstance(rec, Schema):
                if rec.id not in schema_ids:
                    schema_ids[rec.id] = sink.add_schema(rec.name, rec.encoding, rec.data)
                return
            if isinstance(rec, Channel):
                if rec.id not in channel_ids:
                    channel_ids[rec.id] = sink.add_channel(
                        rec.topic,
                        schema_ids.get(rec.schema_id, 0),
                        rec.message_encoding,
                        rec.metadata,
                        bulk=layout.is_bulk_topic(rec.topic),  # frames in chunks of their own
                    )
                    topics[rec.id] = rec.topic
                return
            cid = channel_ids.get(rec.channel_id)
            if cid is None:
                return  # a message whose channel record was lost cannot be decoded
            sink.add_message(cid, rec.log_time, rec.data, rec.publish_time)
            topic = topics[rec.channel_id]
            report.by_topic[topic] = report.by_topic.get(topic, 0) + 1
            report.messages += 1
            if report.first_ns is None or rec.log_time < report.first_ns:
                report.first_ns = rec.log_time
            if report.last_ns is None or rec.log_time > report.last_ns:
                report.last_ns = rec.log_time

        source: BinaryIO = f if invalid_at is None else io.BufferedReader(_Upto(f, invalid_at))
        reader = StreamReader(source, emit_chunks=True, validate_crcs=True)
        try:
            for rec in reader.records:
                if isinstance(rec, Chunk):
                    for item in breakup_chunk(rec, validate_crc=True):
                        if isinstance(item, (Schema, Channel, Message)):
                            add(item)
                    report.chunks += 1
                elif isinstance(rec, (Schema, Channel, Message)):
                    add(rec)
                elif isinstance(rec, Metadata):
                    sink.add_metadata(rec.name, rec.metadata)
                    report.metadata += 1
                elif isinstance(rec, Attachment):
                    sink.add_attachment(
                        rec.name, rec.media_type, rec.data, rec.log_time, rec.create_time
                    )
                    report.attachments += 1
                elif isinstance(rec, DataEnd):
                    report.good_bytes = size  # the summary after it is rebuilt anyway
                    report.complete = True
                    report.stopped_by = "end of data"
                    break
                elif isinstance(rec, Footer):
                    break
                report.good_bytes = f.tell() if invalid_at is None else source.tell()
        except Exception as err:  # whatever a torn record raises: EndOfFile, struct.error, CRC
            report.stopped_by = f"{type(err).__name__}: {err}".rstrip(": ")
            if invalid_at is not None and report.good_bytes == invalid_at:
                report.stopped_by = "invalid opcode 0"
        finally:
            sink.close()
    if not report.complete:
        _peek_cut_chunk(src_path, report.good_bytes, report)
        if not report.stopped_by:
            report.stopped_by = "end of file"
    return report
