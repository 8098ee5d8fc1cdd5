"""recover: a truncated log becomes a complete, indexed one; the report says what was lost."""

from __future__ import annotations

import io

import pytest
from mcap.reader import make_reader
from rec_helpers import flight

from airobots.errors import LogError
from airobots.log.mcap_out import ChunkPolicy
from airobots.log.reader import open_log
from airobots.log.recover import recover
from airobots.recorder.flight_recorder import FlightRecorder, RecorderConfig


@pytest.fixture
def log_bytes(tmp_path):
    cfg = RecorderConfig(batch_max=50, chunk=ChunkPolicy(max_bytes=8000))
    rec = FlightRecorder(tmp_path / "f.mcap", cfg)
    items = flight(200)
    for item in items:
        rec.record(*item)
    rec.close()
    return (tmp_path / "f.mcap").read_bytes(), items


def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, length) of each chunk: cuts and flips aim at the data, whatever the summary's
    size (it repeats every schema, so it grows with the packet table)."""
    summary = make_reader(io.BytesIO(data)).get_summary()
    assert summary is not None
    return sorted((c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes)


def test_complete_file_is_copied_whole(tmp_path, log_bytes):
    _data, items = log_bytes
    report = recover(tmp_path / "f.mcap", tmp_path / "copy.mcap")
    assert report.complete and report.lost_bytes == 0
    with open_log(tmp_path / "copy.mcap") as log:
        assert [d.data for d in log.datagrams()] == [i[1] for i in items]
        assert log.metadata["airobots"]["mode"] == "api"


@pytest.mark.parametrize("fraction", [0.3, 0.6, 0.8])
def test_truncated_file_gives_back_a_prefix(tmp_path, log_bytes, fraction):
    data, items = log_bytes
    last_offset, last_length = _chunks(data)[-1]
    cut = int((last_offset + last_length) * fraction)
    (tmp_path / "cut.mcap").write_bytes(data[:cut])
    report = recover(tmp_path / "cut.mcap", tmp_path / "fixed.mcap")
    assert not report.complete and report.lost_bytes > 0 and report.good_bytes <= cut
    assert report.chunks > 0 and report.messages > 0
    with open_log(tmp_path / "fixed.mcap") as log:
        got = [d.data for d in log.datagrams()]
        assert log.message_count == report.messages
    assert 0 < len(got) < len(items)
    assert got == [i[1] for i in items[: len(got)]]


def test_cut_in_the_summary_loses_nothing(tmp_path, log_bytes):
    data, items = log_bytes
    (tmp_path / "cut.mcap").write_bytes(data[:-30])  # footer and magic gone
    report = recover(tmp_path / "cut.mcap", tmp_path / "fixed.mcap")
    assert report.complete
    with open_log(tmp_path / "fixed.mcap") as log:
        assert [d.data for d in log.datagrams()] == [i[1] for i in items]


def test_corrupt_chunk_stops_at_the_last_good_one(tmp_path, log_bytes):
    data, items = log_bytes
    broken = bytearray(data)
    offset, length = _chunks(data)[len(_chunks(data)) // 2]
    broken[offset + length // 2] ^= 0xFF  # inside the middle chunk
    (tmp_path / "bad.mcap").write_bytes(bytes(broken))
    report = recover(tmp_path / "bad.mcap", tmp_path / "fixed.mcap")
    assert not report.complete
    with open_log(tmp_path / "fixed.mcap") as log:
        got = [d.data for d in log.datagrams()]
    assert got == [i[1] for i in items[: len(got)]]


def test_not_an_mcap_file(tmp_path):
    (tmp_path / "x.mcap").write_bytes(b"hello world, not mcap")
    with pytest.raises(LogError, match="not an MCAP"):
        recover(tmp_path / "x.mcap", tmp_path / "y.mcap")
    with pytest.raises(LogError, match="other than the input"):
        recover(tmp_path / "x.mcap", tmp_path / "x.mcap")
