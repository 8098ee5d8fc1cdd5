"""The image channel: IMAGE (606) fragments, cutting frames and assembling them.

A frame travels as fragments of at most 60000 payload bytes so a datagram
stays under the 64 KiB UDP limit; the assembler keeps partial frames per
camera and drops one still incomplete once a later frame of that camera is
complete (PROTOCOL.md). It is bounded against hostile datagrams: a frame
size limit, fragments that must tile the frame, caps on partial frames.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import ClassVar, Self

from airobots.codecs.crc import crc16
from airobots.codecs.packets import UINT32_MAX, Packet, WireField, check_frame, count
from airobots.codecs.types import Encoding, PacketType
from airobots.errors import PacketError

MAX_PAYLOAD = 60_000
HEADER_SIZE = 44
BYTES_PER_PIXEL = {Encoding.RGBA8: 4}
CAMERA_NAMES = {0: "left", 1: "right", 2: "operator"}
_HEADER = struct.Struct("<11I")
_CRC = struct.Struct("<I")


@dataclass(frozen=True, slots=True)
class ImageFragment(Packet):
    """One datagram of a raw camera frame."""

    TYPE: ClassVar[PacketType] = PacketType.IMAGE
    WIDTH: ClassVar[int] = 32
    SIZE: ClassVar[int] = HEADER_SIZE + 4
    WIRE: ClassVar[tuple[WireField, ...]] = (
        count("camera", 0, 2, "0 left, 1 right, 2 operator"),
        count("frame_seq", 0, UINT32_MAX),
        count("width", 1, 65535, "px"),
        count("height", 1, 65535, "px"),
        count("encoding", 1, 1, "1 = RGBA8"),
        count("frag_index", 0, UINT32_MAX),
        count("frag_count", 1, UINT32_MAX),
        count("offset", 0, UINT32_MAX, "byte"),
        count("timestamp", 0, UINT32_MAX, "1e-4 s"),
    )
    camera: int
    frame_seq: int
    width: int
    height: int
    encoding: int
    frag_index: int
    frag_count: int
    offset: int
    timestamp: int
    payload: bytes

    @property
    def frame_bytes(self) -> int:
        """Size of the whole frame in bytes."""
        return self.width * self.height * BYTES_PER_PIXEL.get(Encoding(self.encoding), 4)

    def raw(self) -> tuple[int, ...]:
        return (
            self.camera,
            self.frame_seq,
            self.width,
            self.height,
            self.encoding,
            self.frag_index,
            self.frag_count,
            self.offset,
            self.timestamp,
        )

    def _validate(self) -> None:
        for spec, value in zip(self.WIRE, self.raw(), strict=True):
            if not spec.lo <= value <= spec.hi:
                raise PacketError(
                    "out_of_range", f"IMAGE {spec.name} must be {spec.lo}..{spec.hi}, got {value}"
                )
        n = len(self.payload)
        if n > MAX_PAYLOAD:
            raise PacketError(
                "out_of_range", f"IMAGE payload must be at most {MAX_PAYLOAD} bytes, got {n}"
            )
        if self.frag_index >= self.frag_count:
            raise PacketError(
                "out_of_range",
                f"IMAGE FragIndex must be below FragCount {self.frag_count}, got {self.frag_index}",
            )
        if self.offset + n > self.frame_bytes:
            raise PacketError(
                "out_of_range",
                f"IMAGE payload at offset {self.offset} (+{n}) passes the frame's "
                f"{self.frame_bytes} bytes",
            )

    def pack(self) -> bytes:
        self._validate()
        size = HEADER_SIZE + len(self.payload) + 4
        head = _HEADER.pack(size, int(self.TYPE), *self.raw()) + self.payload
        return head + _CRC.pack(crc16(head))

    @classmethod
    def unpack(cls, data: bytes | bytearray | memoryview) -> Self:
        size = len(data)
        check_frame(data)
        if size < HEADER_SIZE + 4:
            raise PacketError(
                "bad_size", f"IMAGE needs at least {HEADER_SIZE + 4} bytes, got {size}"
            )
        words = _HEADER.unpack_from(data)
        if words[1] != PacketType.IMAGE:
            raise PacketError("bad_size", f"expected IMAGE, got Type {words[1]}")
        (crc,) = _CRC.unpack_from(data, size - 4)
        view = memoryview(data)
        expected = crc16(view[: size - 4])
        if crc != expected:
            raise PacketError("bad_crc", f"IMAGE CRC should be 0x{expected:04X}, got 0x{crc:04X}")
        fragment = cls(*words[2:], bytes(view[HEADER_SIZE : size - 4]))  # type: ignore[call-arg]
        fragment._validate()
        return fragment

    @classmethod
    def from_raw(cls, *values: int) -> Self:
        """Build a header-only fragment from the nine header integers (empty payload)."""
        fragment = cls(*values, b"")  # type: ignore[arg-type,call-arg]
        fragment._validate()
        return fragment


@dataclass(frozen=True, slots=True)
class Frame:
    """An assembled camera frame; `data` is RGBA8, rows top to bottom."""

    camera: int
    frame_seq: int
    width: int
    height: int
    encoding: int
    timestamp: int
    data: bytes


def fragment_frame(
    camera: int,
    frame_seq: int,
    width: int,
    height: int,
    rgba: bytes | bytearray | memoryview,
    timestamp: int,
    max_payload: int = MAX_PAYLOAD,
) -> list[ImageFragment]:
    """Cut one RGBA8 frame into IMAGE fragments of at most `max_payload` bytes."""
    data = bytes(rgba)
    if len(data) != width * height * 4:
        raise PacketError(
            "bad_size",
            f"a {width}x{height} RGBA8 frame has {width * height * 4} bytes, got {len(data)}",
        )
    if not 0 < max_payload <= MAX_PAYLOAD:
        raise PacketError(
            "out_of_range", f"max_payload must be 1..{MAX_PAYLOAD}, got {max_payload}"
        )
    frag_count = max(1, -(-len(data) // max_payload))
    return [
        ImageFragment(
            camera,
            frame_seq,
            width,
            height,
            int(Encoding.RGBA8),
            i,
            frag_count,
            i * max_payload,
            timestamp,
            data[i * max_payload : (i + 1) * max_payload],
        )
        for i in range(frag_count)
    ]


# Bounds of the assembler, so that no datagram can make a receiver hold much memory.
HARD_MAX_FRAME_BYTES = 4096 * 4096 * 4  # the ceiling of any frame size limit (64 MiB)
MAX_FRAGMENTS = 4096  # per frame: 60000-byte fragments cover the ceiling in 1119
MAX_PARTIAL_PER_CAMERA = 4
MAX_PARTIAL_FRAMES = 8  # in all cameras
MAX_HELD_BYTES = 64 << 20  # payload bytes held in partial frames, in all
# a FrameSeq this far below the last complete one, or a Timestamp this far (1e-4 s) below
# its, is a new stream (a restarted sender), not a late fragment of an old frame
NEW_STREAM_FRAMES = 4
NEW_STREAM_TICKS = 2_500


def frame_limit_bytes(sizes_px: Iterable[tuple[int, int]]) -> int:
    """The frame size limit for cameras of these (width, height) px: the largest RGBA8 frame,
    never above `HARD_MAX_FRAME_BYTES`."""
    largest = max((w * h * 4 for w, h in sizes_px), default=HARD_MAX_FRAME_BYTES)
    return min(largest, HARD_MAX_FRAME_BYTES)


@dataclass
class _Partial:
    fragment: ImageFragment
    order: int  # arrival order of the frame's first fragment, for eviction
    pieces: dict[int, tuple[int, bytes]] = field(default_factory=dict)  # index -> offset, payload
    held_bytes: int = 0


class FrameAssembler:
    """Assembles IMAGE fragments into frames, per camera, in bounded memory.

    A fragment is rejected (and counted by reason) when it does not decode,
    claims a frame above `max_frame_bytes` (`too_large`), a FragCount that
    cannot tile its frame (`bad_tiling`: too few fragments of at most 60000
    bytes, more than `MAX_FRAGMENTS`, an empty payload, or more payload than
    the frame holds), disagrees with the frame it joins (`inconsistent`),
    repeats a FragIndex (`duplicate`), or belongs to a frame older than the
    camera's last complete one (`stale`). A FrameSeq or Timestamp that jumps
    back further than a late fragment could is a new stream (the sender
    restarted): the camera starts over from it.

    Payloads are kept as they came, not in a frame-sized buffer, so memory
    follows the bytes received; a frame is complete only when its fragments'
    offsets tile it exactly. At most `MAX_PARTIAL_PER_CAMERA` partial frames
    per camera, `MAX_PARTIAL_FRAMES` in all and `MAX_HELD_BYTES` of payload
    are held: the oldest partial frame goes first.

    Counters: `frames_completed`; `frames_dropped` and `frames_dropped_by_reason`
    (`superseded`: incomplete when a later frame of the camera completed,
    `evicted`, `not_tiled`, `new_stream`); `fragments_rejected` and
    `rejected_by_reason`; `new_streams`.
    """

    def __init__(self, max_frame_bytes: int = HARD_MAX_FRAME_BYTES) -> None:
        if not 0 < max_frame_bytes <= HARD_MAX_FRAME_BYTES:
            raise PacketError(
                "out_of_range",
                f"the frame size limit must be 1..{HARD_MAX_FRAME_BYTES} bytes, "
                f"got {max_frame_bytes}",
            )
        self.max_frame_bytes = max_frame_bytes
        self._partial: dict[tuple[int, int], _Partial] = {}
        self._last_complete: dict[int, tuple[int, int]] = {}  # camera -> FrameSeq, Timestamp
        self._arrivals = 0
        self._held_bytes = 0
        self.frames_completed = 0
        self.frames_dropped = 0
        self.frames_dropped_by_reason: dict[str, int] = {}
        self.fragments_rejected = 0
        self.rejected_by_reason: dict[str, int] = {}
        self.new_streams = 0

    def _reject(self, reason: str) -> None:
        self.fragments_rejected += 1
        self.rejected_by_reason[reason] = self.rejected_by_reason.get(reason, 0) + 1

    def _drop(self, key: tuple[int, int], reason: str) -> None:
        partial = self._partial.pop(key)
        self._held_bytes -= partial.held_bytes
        self.frames_dropped += 1
        self.frames_dropped_by_reason[reason] = self.frames_dropped_by_reason.get(reason, 0) + 1

    def feed_datagram(self, data: bytes | bytearray | memoryview) -> Frame | None:
        """Decode and feed one datagram; rejected datagrams are counted, never raised."""
        try:
            fragment = ImageFragment.unpack(data)
        except PacketError as err:
            self._reject(err.reason)
            return None
        return self.feed(fragment)

    def _fits(self, fragment: ImageFragment) -> str | None:
        """Why a fragment can never be part of a valid frame, or None."""
        size = fragment.frame_bytes
        if size > self.max_frame_bytes:
            return "too_large"
        n = fragment.frag_count
        if n * MAX_PAYLOAD < size or n > min(size, MAX_FRAGMENTS) or not fragment.payload:
            return "bad_tiling"
        return None

    def _is_new_stream(self, fragment: ImageFragment) -> bool:
        last = self._last_complete.get(fragment.camera)
        if last is None or fragment.frame_seq > last[0]:
            return False
        seq, ts = last
        return seq - fragment.frame_seq > NEW_STREAM_FRAMES or ts - fragment.timestamp > (
            NEW_STREAM_TICKS
        )

    def _start_stream(self, camera: int) -> None:
        for key in [k for k in self._partial if k[0] == camera]:
            self._drop(key, "new_stream")
        del self._last_complete[camera]
        self.new_streams += 1

    def _make_room(self, camera: int) -> None:
        """Evict the oldest partial frames until a new one fits the frame caps."""
        while True:
            mine = [k for k in self._partial if k[0] == camera]
            if len(mine) >= MAX_PARTIAL_PER_CAMERA:
                pool = mine
            elif len(self._partial) >= MAX_PARTIAL_FRAMES:
                pool = list(self._partial)
            else:
                return
            self._drop(min(pool, key=lambda k: self._partial[k].order), "evicted")

    def _make_bytes(self, keep: tuple[int, int], incoming_bytes: int) -> None:
        """Evict the oldest other partial frames until `incoming_bytes` more fit the byte cap
        (one frame alone always fits: the frame limit is below the cap)."""
        while self._held_bytes + incoming_bytes > MAX_HELD_BYTES:
            others = [k for k in self._partial if k != keep]
            if not others:
                return
            self._drop(min(others, key=lambda k: self._partial[k].order), "evicted")

    def feed(self, fragment: ImageFragment) -> Frame | None:
        """Feed one fragment; returns the frame it completes, if any."""
        reason = self._fits(fragment)
        if reason is not None:
            self._reject(reason)
            return None
        camera = fragment.camera
        if self._is_new_stream(fragment):
            self._start_stream(camera)
        last = self._last_complete.get(camera)
        if last is not None and fragment.frame_seq <= last[0]:
            self._reject("stale")
            return None
        key = (camera, fragment.frame_seq)
        payload = fragment.payload
        partial = self._partial.get(key)
        if partial is None:
            self._make_room(camera)
            self._arrivals += 1
            partial = _Partial(fragment, self._arrivals)
            self._partial[key] = partial
        head = partial.fragment
        if (head.width, head.height, head.encoding, head.frag_count) != (
            fragment.width,
            fragment.height,
            fragment.encoding,
            fragment.frag_count,
        ):
            self._reject("inconsistent")
            return None
        if fragment.frag_index in partial.pieces:
            self._reject("duplicate")
            return None
        if partial.held_bytes + len(payload) > head.frame_bytes:
            self._reject("bad_tiling")  # more payload than the frame holds: overlaps
            return None
        self._make_bytes(key, len(payload))
        partial.pieces[fragment.frag_index] = (fragment.offset, payload)
        partial.held_bytes += len(payload)
        self._held_bytes += len(payload)
        if len(partial.pieces) < head.frag_count:
            return None
        data = _tile(partial, head.frame_bytes)
        if data is None:
            self._drop(key, "not_tiled")
            return None
        self._held_bytes -= partial.held_bytes
        del self._partial[key]
        self.frames_completed += 1
        self._last_complete[camera] = (fragment.frame_seq, head.timestamp)
        for other in [k for k in self._partial if k[0] == camera and k[1] < fragment.frame_seq]:
            self._drop(other, "superseded")
        return Frame(
            head.camera,
            head.frame_seq,
            head.width,
            head.height,
            head.encoding,
            head.timestamp,
            data,
        )

    @property
    def incomplete(self) -> int:
        """Frames still waiting for fragments."""
        return len(self._partial)

    @property
    def held_bytes(self) -> int:
        """Payload bytes held in partial frames."""
        return self._held_bytes

    def summary(self) -> str:
        """One line: frames completed, dropped and fragments rejected, by reason."""
        return (
            f"frames completed {self.frames_completed}, dropped {self.frames_dropped} "
            f"({_reasons(self.frames_dropped_by_reason)}), new streams {self.new_streams}; "
            f"fragments rejected {self.fragments_rejected} ({_reasons(self.rejected_by_reason)})"
        )


def _reasons(counts: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "none"


def _tile(partial: _Partial, frame_bytes: int) -> bytes | None:
    """The frame's bytes if the fragments' offsets tile it exactly (no gap, no overlap)."""
    pieces = sorted(partial.pieces.values(), key=lambda piece: piece[0])
    end = 0
    for offset, payload in pieces:
        if offset != end:
            return None
        end += len(payload)
    if end != frame_bytes:
        return None
    return b"".join(payload for _, payload in pieces)
