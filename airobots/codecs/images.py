"""The image channel: IMAGE (606) fragments, cutting frames and assembling them.

A frame travels as fragments of at most 60000 payload bytes so a datagram
stays under the 64 KiB UDP limit; the assembler keeps partial frames per
camera and drops one still incomplete once a later frame of that camera is
complete (PROTOCOL.md).
"""

from __future__ import annotations

import struct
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


@dataclass
class _Partial:
    fragment: ImageFragment
    buffer: bytearray
    seen: set[int] = field(default_factory=set)


class FrameAssembler:
    """Assembles IMAGE fragments into frames, per camera.

    Counters: `frames_completed`, `frames_dropped` (incomplete when a later
    frame of the same camera completed), `fragments_rejected` (undecodable or
    inconsistent with the frame they claim to belong to), `rejected_by_reason`.
    """

    def __init__(self) -> None:
        self._partial: dict[tuple[int, int], _Partial] = {}
        self._last_complete: dict[int, int] = {}
        self.frames_completed = 0
        self.frames_dropped = 0
        self.fragments_rejected = 0
        self.rejected_by_reason: dict[str, int] = {}

    def _reject(self, reason: str) -> None:
        self.fragments_rejected += 1
        self.rejected_by_reason[reason] = self.rejected_by_reason.get(reason, 0) + 1

    def feed_datagram(self, data: bytes | bytearray | memoryview) -> Frame | None:
        """Decode and feed one datagram; rejected datagrams are counted, never raised."""
        try:
            fragment = ImageFragment.unpack(data)
        except PacketError as err:
            self._reject(err.reason)
            return None
        return self.feed(fragment)

    def feed(self, fragment: ImageFragment) -> Frame | None:
        """Feed one fragment; returns the frame it completes, if any."""
        key = (fragment.camera, fragment.frame_seq)
        last = self._last_complete.get(fragment.camera)
        if last is not None and fragment.frame_seq <= last:
            self._reject("stale")
            return None
        partial = self._partial.get(key)
        if partial is None:
            partial = _Partial(fragment, bytearray(fragment.frame_bytes))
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
        if fragment.frag_index in partial.seen:
            self._reject("duplicate")
            return None
        partial.seen.add(fragment.frag_index)
        partial.buffer[fragment.offset : fragment.offset + len(fragment.payload)] = fragment.payload
        if len(partial.seen) < head.frag_count:
            return None
        del self._partial[key]
        self.frames_completed += 1
        self._last_complete[fragment.camera] = fragment.frame_seq
        for other in [
            k for k in self._partial if k[0] == fragment.camera and k[1] < fragment.frame_seq
        ]:
            del self._partial[other]
            self.frames_dropped += 1
        return Frame(
            head.camera,
            head.frame_seq,
            head.width,
            head.height,
            head.encoding,
            head.timestamp,
            bytes(partial.buffer),
        )

    @property
    def incomplete(self) -> int:
        """Frames still waiting for fragments."""
        return len(self._partial)
