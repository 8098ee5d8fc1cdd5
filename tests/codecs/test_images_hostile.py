"""The image channel against crafted IMAGE datagrams: bounded memory, tiling, new streams."""

from __future__ import annotations

import os
import struct

from airobots.codecs import FrameAssembler, crc16, fragment_frame
from airobots.codecs.images import MAX_HELD_BYTES, MAX_PARTIAL_FRAMES, MAX_PARTIAL_PER_CAMERA

LIMIT_320x240 = 320 * 240 * 4


def crafted(
    width: int,
    height: int,
    payload_bytes: int,
    *,
    seq: int = 1,
    camera: int = 0,
    frag_index: int = 0,
    frag_count: int = 1,
    offset: int = 0,
    ts: int = 0,
) -> bytes:
    """An IMAGE datagram with any header claims, built by hand (valid CRC)."""
    payload = os.urandom(payload_bytes)
    size = 44 + payload_bytes + 4
    head = struct.pack(
        "<11I", size, 606, camera, seq, width, height, 1, frag_index, frag_count, offset, ts
    )
    head += payload
    return head + struct.pack("<I", crc16(head))


def test_a_148_byte_datagram_claiming_60000x60000_is_too_large() -> None:
    a = FrameAssembler(LIMIT_320x240)
    data = crafted(60000, 60000, 100)
    assert len(data) == 148
    assert a.feed_datagram(data) is None
    assert a.rejected_by_reason == {"too_large": 1} and a.held_bytes == 0


def test_twenty_192_byte_claims_of_4000x4000_hold_next_to_nothing() -> None:
    limited = FrameAssembler(LIMIT_320x240)
    ceiling = FrameAssembler()  # the hard ceiling only: 64 MiB frames pass the size limit
    for k in range(20):
        data = crafted(4000, 4000, 144, seq=k + 1, frag_count=1100)
        assert len(data) == 192
        limited.feed_datagram(data)
        ceiling.feed_datagram(data)
    assert limited.rejected_by_reason == {"too_large": 20} and limited.incomplete == 0
    assert ceiling.incomplete == MAX_PARTIAL_PER_CAMERA  # the oldest go
    assert ceiling.frames_dropped_by_reason == {"evicted": 20 - MAX_PARTIAL_PER_CAMERA}
    assert ceiling.held_bytes == 144 * MAX_PARTIAL_PER_CAMERA


def test_fragcount_1_with_100_bytes_of_a_320x240_frame_cannot_tile() -> None:
    a = FrameAssembler(LIMIT_320x240)
    assert a.feed_datagram(crafted(320, 240, 100, frag_count=1)) is None
    assert a.rejected_by_reason == {"bad_tiling": 1} and a.frames_completed == 0


def test_offsets_that_leave_a_gap_or_overlap_never_complete() -> None:
    a = FrameAssembler()
    # 2 fragments for a 4x4 frame (64 B): 32 B at 0 and 32 B at 16 (overlap, gap at the end)
    a.feed_datagram(crafted(4, 4, 32, frag_count=2, frag_index=0, offset=0))
    assert a.feed_datagram(crafted(4, 4, 32, frag_count=2, frag_index=1, offset=16)) is None
    assert a.frames_dropped_by_reason == {"not_tiled": 1} and a.incomplete == 0
    # more payload than the frame holds is refused at once
    a.feed_datagram(crafted(4, 4, 40, seq=2, frag_count=2, frag_index=0))
    assert a.feed_datagram(crafted(4, 4, 40, seq=2, frag_count=2, frag_index=1)) is None
    assert a.rejected_by_reason == {"bad_tiling": 1}


def test_partial_frames_capped_in_all_cameras() -> None:
    a = FrameAssembler()
    for k in range(3 * MAX_PARTIAL_PER_CAMERA):
        a.feed_datagram(crafted(320, 240, 1000, seq=k + 1, camera=k % 3, frag_count=6))
    assert a.incomplete == MAX_PARTIAL_FRAMES
    assert a.frames_dropped == 3 * MAX_PARTIAL_PER_CAMERA - MAX_PARTIAL_FRAMES


def test_held_bytes_are_capped() -> None:
    a = FrameAssembler()
    n = 4096 * 4096 * 4 // 60000  # fragments of 60000 B short of a 64 MiB frame: 1118
    for seq in (1, 2):
        for i in range(n):
            a.feed_datagram(
                crafted(
                    4096, 4096, 60000, seq=seq, frag_count=n + 1, frag_index=i, offset=i * 60000
                )
            )
            assert a.held_bytes <= MAX_HELD_BYTES
    assert a.frames_dropped_by_reason == {"evicted": 1}  # the first went for the second
    assert a.incomplete == 1


def test_a_restarted_sender_is_a_new_stream_not_stale() -> None:
    a = FrameAssembler()
    rgba = bytes(8 * 8 * 4)
    for seq in range(1, 200):  # the old run: 10 s of frames at 20 Hz
        for f in fragment_frame(0, seq, 8, 8, rgba, seq * 500, max_payload=100):
            a.feed(f)
    first = [a.feed(f) for f in fragment_frame(0, 0, 8, 8, rgba, 0, max_payload=100)]
    assert first[-1] is not None and first[-1].frame_seq == 0  # the first frame of the new run
    assert a.new_streams == 1 and "stale" not in a.rejected_by_reason
    # a late fragment of a frame just before the last is still stale
    late = fragment_frame(0, 5, 8, 8, rgba, 5 * 500, max_payload=100)
    for f in fragment_frame(0, 6, 8, 8, rgba, 6 * 500, max_payload=100):
        a.feed(f)
    assert a.feed(late[0]) is None and a.rejected_by_reason == {"stale": 1}


def test_summary_names_every_reason() -> None:
    a = FrameAssembler(LIMIT_320x240)
    a.feed_datagram(crafted(60000, 60000, 100))
    a.feed_datagram(crafted(320, 240, 100))
    a.feed_datagram(b"\x00" * 3)
    line = a.summary()
    assert "too_large 1" in line and "bad_tiling 1" in line and "short 1" in line
