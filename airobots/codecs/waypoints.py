"""WAYPOINTS (604): a variable-length list of released waypoints."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import ClassVar, Self

from airobots.codecs.crc import crc16
from airobots.codecs.packets import (
    INT32_MAX,
    INT32_MIN,
    MICRO,
    UINT32_MAX,
    Packet,
    WireField,
    _check_range,
    check_frame,
    count,
    quantize,
    scaled,
)
from airobots.codecs.types import PacketType
from airobots.errors import PacketError

MAX_WAYPOINTS = 255
_HEAD = struct.Struct("<III")  # Length, Type, Count
_ITEM = struct.Struct("<Iiiiii")  # Id, X, Y, Z, Yaw, Hold
_TAIL = struct.Struct("<II")  # Timestamp, CRC
_ID = count("id", 0, UINT32_MAX)
_HOLD = scaled("hold_s", 10_000, "s", 0, INT32_MAX)
_ITEM_FIELDS = (
    _ID,
    scaled("x_m", MICRO, "m", INT32_MIN, INT32_MAX),
    scaled("y_m", MICRO, "m", INT32_MIN, INT32_MAX),
    scaled("z_m", MICRO, "m", INT32_MIN, INT32_MAX),
    scaled("yaw_rad", MICRO, "rad", INT32_MIN, INT32_MAX),
    _HOLD,
)


@dataclass(frozen=True, slots=True)
class Waypoint:
    """One released waypoint: NED position, yaw, and how long to hold it."""

    id: int
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    hold_s: float

    def raw(self) -> tuple[int, ...]:
        """Wire integers: Id, X, Y, Z (1e-6 m), Yaw (1e-6 rad), Hold (1e-4 s)."""
        values = (
            int(self.id),
            quantize(self.x_m, MICRO),
            quantize(self.y_m, MICRO),
            quantize(self.z_m, MICRO),
            quantize(self.yaw_rad, MICRO),
            quantize(self.hold_s, 10_000),
        )
        for spec, value in zip(_ITEM_FIELDS, values, strict=True):
            _check_range("WAYPOINTS", spec, value)
        return values


@dataclass(frozen=True, slots=True)
class Waypoints(Packet):
    """The waypoint list, sent every 2 s and on change."""

    TYPE: ClassVar[PacketType] = PacketType.WAYPOINTS
    WIDTH: ClassVar[int] = 32
    SIZE: ClassVar[int] = 20
    WIRE: ClassVar[tuple[WireField, ...]] = (
        count("count", 0, MAX_WAYPOINTS),
        *_ITEM_FIELDS,
        count("timestamp", 0, UINT32_MAX, "1e-4 s"),
    )
    waypoints: tuple[Waypoint, ...]
    timestamp: int

    def raw(self) -> tuple[int, ...]:
        out: list[int] = [len(self.waypoints)]
        for wp in self.waypoints:
            out.extend(wp.raw())
        out.append(int(self.timestamp))
        return tuple(out)

    def pack(self) -> bytes:
        n = len(self.waypoints)
        if n > MAX_WAYPOINTS:
            raise PacketError("out_of_range", f"WAYPOINTS holds 0..255 waypoints, got {n}")
        if not 0 <= self.timestamp <= UINT32_MAX:
            raise PacketError(
                "out_of_range", f"WAYPOINTS timestamp must be uint32, got {self.timestamp}"
            )
        size = 20 + 24 * n
        body = bytearray(_HEAD.pack(size, int(self.TYPE), n))
        for wp in self.waypoints:
            body += _ITEM.pack(*wp.raw())
        body += struct.pack("<I", self.timestamp)
        return bytes(body) + struct.pack("<I", crc16(body))

    @classmethod
    def unpack(cls, data: bytes | bytearray | memoryview) -> Self:
        size = len(data)
        check_frame(data)
        if size < 20:
            raise PacketError("bad_size", f"WAYPOINTS needs at least 20 bytes, got {size}")
        _, type_id, n = _HEAD.unpack_from(data)
        if type_id != PacketType.WAYPOINTS:
            raise PacketError("bad_size", f"expected WAYPOINTS, got Type {type_id}")
        if n > MAX_WAYPOINTS:
            raise PacketError("out_of_range", f"WAYPOINTS Count must be 0..255, got {n}")
        if size != 20 + 24 * n:
            raise PacketError(
                "bad_size", f"WAYPOINTS with Count {n} needs {20 + 24 * n} bytes, got {size}"
            )
        timestamp, crc = _TAIL.unpack_from(data, size - 8)
        expected = crc16(memoryview(data)[: size - 4])
        if crc != expected:
            raise PacketError(
                "bad_crc", f"WAYPOINTS CRC should be 0x{expected:04X}, got 0x{crc:04X}"
            )
        items = []
        for i in range(n):
            wid, x, y, z, yaw, hold = _ITEM.unpack_from(data, 12 + 24 * i)
            if hold < 0:
                _check_range("WAYPOINTS", _HOLD, hold)
            items.append(Waypoint(wid, x / MICRO, y / MICRO, z / MICRO, yaw / MICRO, hold / 10_000))
        return cls(tuple(items), timestamp)

    @classmethod
    def from_raw(cls, *values: int) -> Self:
        """Build from the wire integers: Count, N x 6 item fields, Timestamp."""
        if not values:
            raise PacketError("bad_size", "WAYPOINTS needs at least Count and Timestamp")
        n = values[0]
        if len(values) != 2 + 6 * n:
            raise PacketError("bad_size", f"WAYPOINTS Count {n} needs {2 + 6 * n} fields")
        items = []
        for i in range(n):
            wid, x, y, z, yaw, hold = values[1 + 6 * i : 7 + 6 * i]
            for spec, value in zip(_ITEM_FIELDS, (wid, x, y, z, yaw, hold), strict=True):
                _check_range("WAYPOINTS", spec, value)
            items.append(Waypoint(wid, x / MICRO, y / MICRO, z / MICRO, yaw / MICRO, hold / 10_000))
        return cls(tuple(items), values[-1])
