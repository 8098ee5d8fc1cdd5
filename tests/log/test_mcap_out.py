"""The chunked MCAP writer, read back by the `mcap` library; crash and full-disk behaviour."""

from __future__ import annotations

import errno
import io

import pytest
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader

from airobots.errors import LogError
from airobots.log.mcap_out import ChunkPolicy, McapSink


def _write(sink: McapSink, n: int, t0: int = 1000, step: int = 1_000_000) -> None:
    sid = sink.add_schema("s", "", b"")
    a = sink.add_channel("/a", sid, "raw")
    b = sink.add_channel("/b", sid, "raw")
    for i in range(n):
        sink.add_message(a if i % 3 else b, t0 + i * step, b"m%d" % i)


@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_roundtrip_with_the_mcap_library(tmp_path, compression):
    path = tmp_path / "x.mcap"
    sink = McapSink(path, compression=compression, policy=ChunkPolicy(max_bytes=2000))
    sink.add_metadata("airobots", {"k": "v"})
    _write(sink, 1000)
    sink.add_attachment("vehicle.toml", "application/toml", b"mass = 1", log_time_ns=5)
    sink.close()
    with open(path, "rb") as f:
        reader = make_reader(f)
        msgs = [m.data for _, _, m in reader.iter_messages()]
        assert msgs == [b"m%d" % i for i in range(1000)]
        summary = reader.get_summary()
        assert summary.statistics.message_count == 1000
        assert summary.statistics.channel_message_counts == {1: 666, 2: 334}
        assert len(summary.chunk_indexes) > 5
        assert [m.metadata for m in reader.iter_metadata()] == [{"k": "v"}]
        assert [a.data for a in reader.iter_attachments()] == [b"mass = 1"]
        only_b = [m.data for _, _, m in reader.iter_messages(topics=["/b"])]
        assert only_b == [b"m%d" % i for i in range(0, 1000, 3)]
    with open(path, "rb") as f:  # every record's CRC, the data section's included
        records = list(StreamReader(f, validate_crcs=True).records)
    assert sum(1 for r in records if r.__class__.__name__ == "Message") == 1000


def test_chunks_close_by_log_time_age(tmp_path):
    sink = McapSink(
        tmp_path / "x.mcap", policy=ChunkPolicy(max_bytes=1 << 30, max_age_ns=500_000_000)
    )
    _write(sink, 300, step=10_000_000)  # 3 s at 100 Hz
    sink.close()
    with open(tmp_path / "x.mcap", "rb") as f:
        chunks = [r for r in StreamReader(f, emit_chunks=True).records if isinstance(r, Chunk)]
    assert len(chunks) >= 6
    assert all(c.message_end_time - c.message_start_time <= 500_000_000 for c in chunks)


def test_tick_closes_an_idle_chunk(tmp_path):
    path = tmp_path / "x.mcap"
    sink = McapSink(path, policy=ChunkPolicy(max_age_ns=500_000_000))
    _write(sink, 3)
    size_before = path.stat().st_size
    sink.tick(0)
    sink.tick(600_000_000)  # the chunk has been open 0.6 s on the caller's clock
    assert path.stat().st_size > size_before
    sink.close()


class _TinyDisk(io.FileIO):
    """A real file that raises ENOSPC once `limit` bytes were written."""

    def __init__(self, path, limit):
        super().__init__(path, "w+b")
        self.limit = limit

    def write(self, data):
        if self.tell() + len(data) > self.limit:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(data)


def test_full_disk_stops_with_one_error_and_leaves_a_readable_file(tmp_path):
    path = tmp_path / "x.mcap"
    disk = _TinyDisk(path, 12_000)
    sink = McapSink(stream=disk, compression="none", policy=ChunkPolicy(max_bytes=3000))
    with pytest.raises(LogError, match="disk full"):
        _write(sink, 10_000)
    with pytest.raises(LogError, match="disk full"):  # it stays stopped
        sink.add_message(1, 1, b"more")
    disk.close()
    with open(path, "rb") as f:
        reader = make_reader(f)
        msgs = [m.data for _, _, m in reader.iter_messages()]
    assert 100 < len(msgs) < 10_000
    assert msgs == [b"m%d" % i for i in range(len(msgs))]  # a prefix, in order


def test_other_write_errors_are_log_errors(tmp_path):
    class Broken(io.BytesIO):
        def write(self, data):
            raise OSError(errno.EIO, "Input/output error")

    with pytest.raises(LogError, match="cannot write"):
        McapSink(stream=Broken())
