"""RawDatagram payloads read by slicing and a tail cache give what the protobuf parser gives."""

from __future__ import annotations

import pytest
from google.protobuf.message import DecodeError

from airobots.log import schemas, wire_pb
from airobots.log.raw_datagrams import RawDatagramReader


def _parsed(payload: bytes) -> tuple:
    msg = schemas.message_class(schemas.RAW_DATAGRAM)()
    msg.ParseFromString(payload)
    return (
        msg.receive_time_ns,
        msg.data,
        msg.direction,
        msg.packet_type,
        (msg.src_host, msg.src_port),
        (msg.dst_host, msg.dst_port),
        msg.valid,
        msg.reject_reason,
    )


def _read(reader: RawDatagramReader, payload: bytes) -> tuple:
    t, data, f = reader.read(memoryview(payload))
    return (t, data, f.direction, f.packet_type, f.src, f.dst, f.valid, f.reject_reason)


ROUTE = wire_pb.raw_route(("127.0.0.1", 9020), ("127.0.0.1", 40000), "in", "WRENCH")


@pytest.mark.parametrize(
    "payload",
    [
        wire_pb.raw_datagram(b"\x2c\x00" * 22, 1_765 * 10**15, ROUTE, wire_pb.VALID_TRUE),
        wire_pb.raw_datagram(b"", 5, ROUTE, wire_pb.raw_validity("bad_crc")),  # rejected
        wire_pb.raw_datagram(b"x" * 127, (1 << 64) - 1, ROUTE, wire_pb.VALID_TRUE),
        wire_pb.raw_datagram(b"y" * 300, 7, ROUTE, wire_pb.VALID_TRUE),  # 2-byte length: parser
        # a tail that sets the data again: the parser's last value wins, so no fast path
        wire_pb.raw_datagram(b"first", 9, ROUTE, wire_pb.length_delimited(1, b"second")),
        # another writer's field order: time first
        b"\x11" + (42).to_bytes(8, "little") + b"\x0a\x03abc" + ROUTE,
    ],
)
def test_the_fast_read_is_the_parsers(payload: bytes) -> None:
    reader = RawDatagramReader()
    assert _read(reader, payload) == _parsed(payload)
    assert _read(reader, payload) == _parsed(payload)  # again, from the tail cache


def test_one_tail_parsed_once_per_flow_and_a_damaged_payload_is_a_decode_error() -> None:
    reader = RawDatagramReader()
    for k in range(100):
        reader.read(wire_pb.raw_datagram(bytes([k]) * 40, k, ROUTE, wire_pb.VALID_TRUE))
    assert len(reader._flows) == 1 and reader._parses == 0
    good = wire_pb.raw_datagram(b"z" * 40, 1, ROUTE, wire_pb.VALID_TRUE)
    with pytest.raises(DecodeError):
        reader.read(good[:-3] + b"\xff\xff\xff")  # a tail that does not parse
    with pytest.raises(DecodeError):
        reader.read(b"\x0a\x7f" + b"short")
