"""IMAGE fragments: cutting, assembling, dropping incomplete frames, rejecting bad ones."""

from __future__ import annotations

import os

import pytest

from airobots.codecs import MAX_PAYLOAD, FrameAssembler, decode, fragment_frame
from airobots.errors import PacketError


def frame_bytes(w: int, h: int) -> bytes:
    return os.urandom(w * h * 4)


def test_cut_and_assemble_in_any_order() -> None:
    data = frame_bytes(320, 240)
    fragments = fragment_frame(1, 5, 320, 240, data, 777)
    assert len(fragments) == -(-len(data) // MAX_PAYLOAD)
    datagrams = [f.pack() for f in fragments]
    assert all(len(d) <= 60_000 + 48 for d in datagrams)
    assembler = FrameAssembler()
    frames = [assembler.feed_datagram(d) for d in reversed(datagrams)]
    frame = frames[-1]
    assert frame is not None and frames[:-1] == [None] * (len(frames) - 1)
    assert (frame.camera, frame.frame_seq, frame.width, frame.height) == (1, 5, 320, 240)
    assert frame.data == data and frame.timestamp == 777
    assert assembler.frames_completed == 1 and assembler.incomplete == 0


def test_incomplete_frame_dropped_when_later_one_completes() -> None:
    assembler = FrameAssembler()
    first = fragment_frame(0, 1, 320, 240, frame_bytes(320, 240), 0)
    second = fragment_frame(0, 2, 320, 240, frame_bytes(320, 240), 1)
    other_camera = fragment_frame(1, 1, 320, 240, frame_bytes(320, 240), 0)
    for f in first[:-1] + other_camera[:-1]:
        assert assembler.feed(f) is None
    for f in second:
        assembler.feed(f)
    assert assembler.frames_completed == 1
    assert assembler.frames_dropped == 1  # camera 0 frame 1; camera 1 still waits
    assert assembler.incomplete == 1
    assert assembler.feed(first[-1]) is None  # stale now
    assert assembler.feed(other_camera[-1]) is not None
    assert assembler.fragments_rejected == 1


def test_rejected_fragments_counted_by_reason() -> None:
    assembler = FrameAssembler()
    good = fragment_frame(0, 1, 8, 8, frame_bytes(8, 8), 0, max_payload=100)
    bad = bytearray(good[0].pack())
    bad[-5] ^= 0xFF
    assert assembler.feed_datagram(bytes(bad)) is None
    assert assembler.feed_datagram(b"\x01\x02") is None
    assembler.feed(good[0])
    assert assembler.feed(good[0]) is None  # duplicate
    assert assembler.rejected_by_reason == {"bad_crc": 1, "short": 1, "duplicate": 1}
    assert assembler.fragments_rejected == 3


def test_fragment_round_trip_and_bounds() -> None:
    fragment = fragment_frame(2, 9, 4, 2, bytes(range(32)), 5, max_payload=12)[1]
    assert decode(fragment.pack()) == fragment
    with pytest.raises(PacketError, match="32 bytes"):
        fragment_frame(0, 0, 4, 2, b"\x00" * 31, 0)
