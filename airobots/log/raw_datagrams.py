"""RawDatagram messages read back at the scanner's speed.

The recorder writes every RawDatagram as `data`, `receive_time_ns`, then a tail that
is the same for every datagram of one flow (addresses, direction, type, validity:
`wire_pb.raw_datagram`). So a message of that layout is read by slicing its head and
looking its tail up in a cache, parsed once per flow; any other layout (another
writer's field order) goes through the protobuf parser, with the same result.
Where the time went before (a 10-minute log): docs/performance.md, One reader.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from google.protobuf.message import DecodeError

from airobots.log import schemas

_DATA_KEY = 0x0A  # field 1, length-delimited
_TIME_KEY = 0x11  # field 2, fixed64
MAX_FLOWS = 4096  # distinct tails cached; past this a log of odd tails takes the slow path

Address = tuple[str, int]


@dataclass(frozen=True)
class Flow:
    """What the tail of a RawDatagram says: the same for every datagram of a flow."""

    direction: str
    packet_type: str
    src: Address
    dst: Address
    valid: bool
    reject_reason: str


class RawDatagramReader:
    """Reads RawDatagram payloads into (receive time ns, data, Flow)."""

    def __init__(self) -> None:
        self._cls: Any = schemas.message_class(schemas.RAW_DATAGRAM)
        self._flows: dict[bytes, Flow | None] = {}
        self._msg: Any = self._cls()
        self._parses = 0

    def read(self, payload: memoryview | bytes) -> tuple[int, bytes, Flow]:
        """One payload; raises DecodeError as the protobuf parser does."""
        n = len(payload)
        if n > 11 and payload[0] == _DATA_KEY:
            size = payload[1]
            end = 2 + size
            if size < 0x80 and end + 9 <= n and payload[end] == _TIME_KEY:
                tail = bytes(payload[end + 9 :])
                flow = self._flows.get(tail, _UNSEEN)
                if flow is _UNSEEN:
                    flow = self._tail_flow(tail)
                if flow is not None:
                    time_ns = int.from_bytes(payload[end + 1 : end + 9], "little")
                    return time_ns, bytes(payload[2:end]), flow
        return self._parse(payload)

    def _tail_flow(self, tail: bytes) -> Flow | None:
        """The Flow of a tail, or None when the tail could change the head's fields."""
        flow = None
        fields = _fields_of(tail)
        if -1 not in fields and fields.isdisjoint((1, 2)):
            msg = self._cls()
            try:
                msg.ParseFromString(tail)
                flow = _flow(msg)
            except DecodeError:
                flow = None  # the whole payload is parsed, and its error raised, below
        if len(self._flows) < MAX_FLOWS:
            self._flows[tail] = flow
        return flow

    def _parse(self, payload: memoryview | bytes) -> tuple[int, bytes, Flow]:
        self._parses += 1
        if self._parses % PARSES_PER_MESSAGE == 0:
            self._msg = self._cls()  # a parsed message's arena only grows: renew it
        msg = self._msg
        msg.ParseFromString(payload)
        return msg.receive_time_ns, msg.data, _flow(msg)


# a protobuf message re-parsed keeps every earlier payload in its arena (upb): one object
# serves this many parses, then a new one
PARSES_PER_MESSAGE = 1024
_UNSEEN: Any = object()


def _flow(msg: Any) -> Flow:
    return Flow(
        msg.direction,
        msg.packet_type,
        (msg.src_host, msg.src_port),
        (msg.dst_host, msg.dst_port),
        msg.valid,
        msg.reject_reason,
    )


def _fields_of(data: bytes) -> set[int]:
    """The field numbers in a protobuf byte string ({-1} if it is not well formed)."""
    out: set[int] = set()
    i, n = 0, len(data)
    while i < n:
        key, i = _varint(data, i)
        if key < 0:
            return {-1}
        wire = key & 7
        if wire == 0:
            _, i = _varint(data, i)
            if i < 0:
                return {-1}
        elif wire == 1:
            i += 8
        elif wire == 2:
            size, i = _varint(data, i)
            if i < 0:
                return {-1}
            i += size
        elif wire == 5:
            i += 4
        else:
            return {-1}
        if i > n:
            return {-1}
        out.add(key >> 3)
    return out


def _varint(data: bytes, i: int) -> tuple[int, int]:
    """(value, next index), or (-1, -1) past the end."""
    value = shift = 0
    while i < len(data):
        b = data[i]
        i += 1
        value |= (b & 0x7F) << shift
        if b < 0x80:
            return value, i
        shift += 7
    return -1, -1
