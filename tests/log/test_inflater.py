"""Chunks decompressed in a child process (`log.inflater`): forced on for small logs, the
same messages, rows and errors as the inline path, and no process or shared memory left
behind however the reader stops."""

from __future__ import annotations

import multiprocessing
import os
import pickle
import signal
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import ClassVar

import psutil
import pytest
from mcap.writer import CompressionType, IndexType, Writer

from airobots.errors import LogError
from airobots.log import inflater
from airobots.log.flight import load_flight
from airobots.log.mcap_scan import (
    ChunkMessages,
    open_mapped,
    read_summary,
    scan_chunks,
)

pytestmark = pytest.mark.skipif(sys.platform not in ("linux", "darwin"), reason="Linux, macOS")


class _Recorded(inflater.ChunkInflater):
    """The children started, to ask them what they served."""

    started: ClassVar[list[inflater.ChunkInflater]] = []

    def __init__(self, *args: object, **kwargs: object) -> None:
        super().__init__(*args, **kwargs)  # type: ignore[arg-type]
        _Recorded.started.append(self)


@pytest.fixture
def child(monkeypatch: pytest.MonkeyPatch) -> Iterator[list[inflater.ChunkInflater]]:
    """The child path forced on, patient (it serves every chunk), its children listed."""
    monkeypatch.setenv(inflater.ENV, "1")
    monkeypatch.setattr(inflater, "PATIENCE_S", 30.0)
    monkeypatch.setattr(inflater, "ChunkInflater", _Recorded)
    _Recorded.started = []
    yield _Recorded.started


def _write(path: Path, messages: int = 400) -> None:
    """Three channels interleaved in many small zstd chunks (the reference writer)."""
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=2000, compression=CompressionType.ZSTD, index_types=IndexType.ALL)
        w.start()
        sid = w.register_schema("s", "protobuf", b"")
        ids = [w.register_channel(f"/t{k}", "protobuf", sid) for k in range(3)]
        for n in range(messages):
            payload = bytes([n % 256]) * (n % 97 + 1)
            w.add_message(ids[n % 3], log_time=1000 + n, data=payload, publish_time=1000 + n)
        w.finish()


def _all(path: Path, name: str = "x.mcap") -> list[tuple[int, list, list[bytes], list]]:
    mm = open_mapped(path)
    summary = read_summary(mm, name)
    out = []
    for chunk in scan_chunks(mm, summary, set(summary.channels), name=name):
        for cid in sorted(chunk):
            times, payloads, offsets = chunk[cid]
            out.append((cid, times, [bytes(p) for p in payloads], offsets))
    mm.close()
    return out


def _children() -> list[psutil.Process]:
    return [
        p
        for p in psutil.Process().children(recursive=True)
        if "inflate_child" in " ".join(p.cmdline())
    ]


def _shm() -> set[str]:
    return set(os.listdir("/dev/shm")) if os.path.isdir("/dev/shm") else set()


def test_the_child_gives_every_channel_byte_for_byte(
    tmp_path: Path, child: list[inflater.ChunkInflater], monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "x.mcap"
    _write(path)
    with_child = _all(path)
    (started,) = child
    chunks = len(read_summary(open_mapped(path), "x").chunks)
    assert chunks > 10 and started.served == chunks - 1  # the first while it starts
    monkeypatch.setenv(inflater.ENV, "0")
    assert _all(path) == with_child
    assert len(child) == 1  # none started with the variable at 0


def test_the_golden_flight_loads_the_same(
    golden_dir: Path, child: list[inflater.ChunkInflater], monkeypatch: pytest.MonkeyPatch
) -> None:
    """replay's input (every packet array, event and image of the flight) byte for byte."""
    path = golden_dir / "contact.mcap"
    with_child = pickle.dumps(load_flight(path))
    assert child and sum(c.served for c in child) >= 20
    monkeypatch.setenv(inflater.ENV, "0")
    assert pickle.dumps(load_flight(path)) == with_child


def test_small_logs_stay_inline(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(inflater.ENV, raising=False)
    monkeypatch.setattr(inflater, "ChunkInflater", _Recorded)
    _Recorded.started = []
    path = tmp_path / "x.mcap"
    _write(path)
    _all(path)
    assert _Recorded.started == []
    assert not inflater.wanted([1 << 20] * 100) and inflater.wanted([1 << 20] * 256)


def _damage(path: Path, at_chunk: int, crc_only: bool) -> int:
    """Flip a byte of one chunk's compressed records, or of its CRC; the chunk's offset."""
    summary = read_summary(open_mapped(path), "x")
    ref = summary.chunks[at_chunk]
    data = bytearray(path.read_bytes())
    # opcode, length, start, end, size, then the CRC; the compressed records are last
    where = ref.offset + 9 + 24 if crc_only else ref.offset + ref.length - 5
    data[where] ^= 0x5A
    path.write_bytes(bytes(data))
    return ref.offset


@pytest.mark.parametrize("crc_only", [False, True])
def test_a_damaged_chunk_is_the_same_error_line(
    tmp_path: Path,
    child: list[inflater.ChunkInflater],
    monkeypatch: pytest.MonkeyPatch,
    crc_only: bool,
) -> None:
    path = tmp_path / "x.mcap"
    _write(path)
    offset = _damage(path, 6, crc_only)
    with pytest.raises(LogError) as with_child:
        _all(path)
    assert child and child[0].served == 5  # chunks 1-5, then the damaged one inline
    assert f"the chunk at byte {offset} is damaged" in str(with_child.value)
    monkeypatch.setenv(inflater.ENV, "0")
    with pytest.raises(LogError) as inline:
        _all(path)
    assert str(with_child.value) == str(inline.value)
    assert not _children()


@pytest.mark.parametrize("how", ["close", "raise"])
def test_stopping_early_leaves_no_child_and_no_shared_memory(
    tmp_path: Path, child: list[inflater.ChunkInflater], how: str
) -> None:
    path = tmp_path / "x.mcap"
    _write(path)
    before = _shm()
    mm = open_mapped(path)
    summary = read_summary(mm, "x")
    chunks = scan_chunks(mm, summary, set(summary.channels))
    seen: list[ChunkMessages] = []

    def read_three() -> None:
        for chunk in chunks:
            seen.append(chunk)
            if len(seen) == 3:
                assert [p.pid for p in _children()] == [child[0].pid]
                if how == "raise":
                    raise KeyboardInterrupt  # Ctrl-C in the middle of a read
                return

    if how == "raise":
        with pytest.raises(KeyboardInterrupt):
            read_three()
    else:
        read_three()
    chunks.close()
    assert not psutil.pid_exists(child[0].pid)
    assert _children() == [] and multiprocessing.active_children() == []
    assert _shm() <= before
    seen.clear()
    mm.close()


def test_a_killed_child_is_an_error_not_a_hang(
    tmp_path: Path, child: list[inflater.ChunkInflater]
) -> None:
    path = tmp_path / "x.mcap"
    _write(path)
    mm = open_mapped(path)
    summary = read_summary(mm, "x.mcap")
    chunks = scan_chunks(mm, summary, set(summary.channels), name="x.mcap")
    next(chunks)
    next(chunks)
    os.kill(child[0].pid, signal.SIGKILL)
    died = r"^x.mcap: the process decompressing its chunks \(pid \d+\) ended \(killed by signal 9\)"
    with pytest.raises(LogError, match=died):
        for _ in chunks:
            pass
    assert _children() == []
    mm.close()
