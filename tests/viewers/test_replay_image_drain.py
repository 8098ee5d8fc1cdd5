"""Replay's image stream lets Rerun's writer drain on a thread: frames all arrive, in order,
and a writer failure reaches the reading thread instead of vanishing with the thread."""

from __future__ import annotations

import platform
import sys
from pathlib import Path

import pyarrow as pa
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from airobots.log.flight import LoggedImage
from airobots.log.mcap_scan import RecordBuffers
from airobots.viewers import replay
from airobots.viewers.replay import BATCHES_IN_FLIGHT, IMAGE_BATCH, ReplayStats


def _frames(n: int, w: int = 8, h: int = 6) -> list[LoggedImage]:
    return [
        LoggedImage(
            "left", 10_000_000 * k, 10_000_000 * k, w, h, "rgba8", bytes([k % 251]) * (w * h * 4)
        )
        for k in range(n)
    ]


def _stream(rec: rr.RecordingStream) -> replay._ImageStream:
    return replay._ImageStream(replay._Sender(rec, replay._Clock.empty(), ReplayStats()))


def test_every_frame_reaches_the_rrd_through_the_drains(tmp_path: Path) -> None:
    out = tmp_path / "frames.rrd"
    rec = rr.RecordingStream("airobots_test", recording_id="drain")
    rec.save(out)
    n = IMAGE_BATCH * (2 * BATCHES_IN_FLIGHT + 1) + 5  # several drains and a partial batch
    stream = _stream(rec)
    for frame in _frames(n):
        stream(frame)
    stream.flush()
    rec.flush()
    pixels: dict[int, bytes] = {}  # frame time -> its bytes
    for chunk in RrdReader(str(out)).stream():
        if chunk.is_static or chunk.entity_path != "/camera/left":
            continue
        batch = chunk.to_record_batch()
        times = batch.column("log_time").cast(pa.int64()).to_pylist()
        for t, cell in zip(times, batch.column("Image:buffer").to_pylist(), strict=True):
            pixels[t] = bytes(cell[0])
    assert len(pixels) == n
    # whole frames: a staging buffer reused while Rerun still held it would show through
    for k, t in enumerate(sorted(pixels)):
        assert pixels[t] == bytes([k % 251]) * (8 * 6 * 4)


def test_a_staging_buffer_is_reused_only_once_nothing_views_it() -> None:
    pool = RecordBuffers(keep=4)
    batch = replay._FrameBatch(pool)
    batch.add(1, 1, b"a" * 10)
    batch.add(2, 2, b"b" * 10)
    held = batch.blobs()  # what Rerun keeps until its writer has taken the batch
    batch.clear()
    batch.add(3, 3, b"c" * 10)
    assert held.to_pylist() == [list(b"a" * 10), list(b"b" * 10)]  # not written under it
    assert batch.blobs().to_pylist() == [list(b"c" * 10)]
    batch.clear()
    del held
    batch.add(4, 4, b"d" * 12)
    batch.add(5, 5, b"e" * 3000)  # larger than the buffer: it grows
    assert batch.blobs().to_pylist() == [list(b"d" * 12), list(b"e" * 3000)]


def test_a_writer_failure_is_raised_on_the_reading_thread(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    rec = rr.RecordingStream("airobots_test", recording_id="fail")
    rec.save(tmp_path / "fail.rrd")

    def broken(*_: object, **__: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(rr.RecordingStream, "flush", broken)
    stream = _stream(rec)
    with pytest.raises(OSError, match="No space left"):
        for frame in _frames(IMAGE_BATCH * (BATCHES_IN_FLIGHT + 1)):
            stream(frame)
        stream.flush()


@pytest.mark.skipif(
    not sys.platform.startswith("linux") or platform.libc_ver()[0] != "glibc",
    reason="glibc's mallopt",
)
def test_replay_keeps_freed_memory_for_reuse_under_glibc() -> None:
    assert replay.reuse_freed_memory()  # glibc accepted both settings
