"""The fast MCAP pass against files written by the reference `mcap` writer."""

from __future__ import annotations

from pathlib import Path

import pytest
import zstandard
from mcap.writer import CompressionType, IndexType, Writer

from airobots.errors import LogError
from airobots.log.mcap_scan import (
    RecordBuffers,
    open_mapped,
    proto_fields,
    read_summary,
    scan_chunks,
)


def _write(path: Path, index_types: IndexType, compression: CompressionType) -> dict[int, list]:
    """Three channels, interleaved, small chunks; returns channel -> [(time, payload)]."""
    expected: dict[int, list] = {}
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=200, compression=compression, index_types=index_types)
        w.start()
        sid = w.register_schema("s", "protobuf", b"")
        ids = [w.register_channel(f"/t{k}", "protobuf", sid) for k in range(3)]
        for n in range(100):
            cid = ids[n % 3]
            payload = bytes([n % 256]) * (n % 7 + 1)
            w.add_message(cid, log_time=1000 + n, data=payload, publish_time=1000 + n)
            expected.setdefault(cid, []).append((1000 + n, payload))
        w.add_attachment(5, 6, "plan.csv", "text/csv", b"t,x,y,z\n")
        w.add_metadata("airobots", {"mode": "test", "host": "h"})
        w.finish()
    return expected


@pytest.mark.parametrize("index_types", [IndexType.ALL, IndexType.CHUNK, IndexType.NONE])
@pytest.mark.parametrize(
    "compression", [CompressionType.ZSTD, CompressionType.LZ4, CompressionType.NONE]
)
def test_scan_matches_what_was_written(
    tmp_path: Path, index_types: IndexType, compression: CompressionType
) -> None:
    path = tmp_path / "x.mcap"
    expected = _write(path, index_types, compression)
    mm = open_mapped(path)
    summary = read_summary(mm, str(path))
    assert {topic for topic, _ in summary.channels.values()} == {"/t0", "/t1", "/t2"}
    assert summary.message_count == 100
    assert (summary.start_ns, summary.end_ns) == (1000, 1099)
    (att,) = summary.attachments.values()
    assert (att.name, att.media_type, att.data, att.log_time_ns) == (
        "plan.csv",
        "text/csv",
        b"t,x,y,z\n",
        6,
    )
    assert summary.metadata == {"airobots": {"mode": "test", "host": "h"}}
    assert len(summary.chunks) > 5
    wanted = {c for c, (topic, _) in summary.channels.items() if topic != "/t1"}
    got: dict[int, list] = {}
    for chunk in scan_chunks(mm, summary, wanted, 1010, 1090):
        for cid, (times, payloads, _) in chunk.items():
            got.setdefault(cid, []).extend(
                (t, bytes(p)) for t, p in zip(times, payloads, strict=True)
            )
    mm.close()
    want = {c: [m for m in msgs if 1010 <= m[0] < 1090] for c, msgs in expected.items()}
    assert got == {c: want[c] for c in wanted}


def test_reused_buffers_never_overwrite_a_payload_still_viewed(tmp_path: Path) -> None:
    """Chunks decompress into reused buffers; payloads a reader keeps as views (not copied)
    still hold their own bytes after the whole file is read, and the buffers were reused
    once the views were gone."""
    path = tmp_path / "x.mcap"
    expected = _write(path, IndexType.ALL, CompressionType.ZSTD)
    mm = open_mapped(path)
    summary = read_summary(mm, str(path))
    kept: dict[int, list] = {}
    for chunk in scan_chunks(mm, summary, set(summary.channels)):
        for cid, (times, payloads, _) in chunk.items():
            kept.setdefault(cid, []).extend(zip(times, payloads, strict=True))
    assert {c: [(t, bytes(p)) for t, p in msgs] for c, msgs in kept.items()} == expected
    del kept
    buffers = RecordBuffers()
    first = buffers.decompress(zstandard.ZstdCompressor().compress(b"a" * 500), 500)
    buffers.give(first)
    view = memoryview(first)
    second = buffers.decompress(zstandard.ZstdCompressor().compress(b"b" * 400), 400)
    assert second is not first and bytes(view) == b"a" * 500  # viewed: not reused
    view.release()
    third = buffers.decompress(zstandard.ZstdCompressor().compress(b"c" * 300), 300)
    assert third is first and third == b"c" * 300
    mm.close()


def test_a_chunk_of_another_size_than_its_header_is_a_log_error() -> None:
    data = zstandard.ZstdCompressor().compress(b"x" * 100)
    for size in (99, 101):
        with pytest.raises(LogError, match=f"other than its {size} bytes"):
            RecordBuffers().decompress(data, size)


def test_torn_file_is_a_log_error(tmp_path: Path) -> None:
    path = tmp_path / "x.mcap"
    _write(path, IndexType.ALL, CompressionType.ZSTD)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    mm = open_mapped(path)
    with pytest.raises(LogError, match="recover"):
        read_summary(mm, str(path))
    mm.close()


def test_proto_fields_by_hand() -> None:
    # field 2 fixed32 = 320, field 4 string "rgba8", field 6 bytes b"\x01\x02", field 9 varint 300
    msg = b"\x15" + (320).to_bytes(4, "little") + b"\x22\x05rgba8" + b"\x32\x02\x01\x02"
    msg += b"\x48\xac\x02"
    f = proto_fields(memoryview(msg))
    assert f[2] == 320 and f[9] == 300
    assert bytes(f[4]) == b"rgba8" and bytes(f[6]) == b"\x01\x02"  # type: ignore[arg-type]
