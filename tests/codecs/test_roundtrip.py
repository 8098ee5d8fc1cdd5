"""Round trips and properties: any bytes give a packet or a PacketError."""

from __future__ import annotations

import contextlib
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from airobots.codecs import (
    PACKET_CLASSES,
    CInputs,
    EEForce,
    FixedPacket,
    Joystick,
    MInputs,
    MState,
    Omega,
    PacketType,
    Pose,
    SimCtl,
    TimestampUnwrapper,
    Waypoint,
    Waypoints,
    Wrench,
    crc16,
    decode,
    ticks_from_ns,
)
from airobots.errors import PacketError

FIXED = [cls for cls in PACKET_CLASSES.values() if issubclass(cls, FixedPacket)]


def raw_values(cls: type[FixedPacket]) -> st.SearchStrategy[tuple[int, ...]]:
    return st.tuples(*(st.integers(spec.lo, spec.hi) for spec in cls.WIRE))


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(FIXED).flatmap(lambda cls: st.tuples(st.just(cls), raw_values(cls))))
def test_every_valid_packet_survives_exactly(
    case: tuple[type[FixedPacket], tuple[int, ...]],
) -> None:
    cls, raw = case
    packet = cls.from_raw(*raw)
    data = packet.pack()
    assert len(data) == cls.SIZE
    again = decode(data)
    assert again == packet
    assert again.raw() == raw
    # physical -> wire -> physical is exact to the field's resolution
    assert cls(**again.fields()).pack() == data


@settings(max_examples=2000, deadline=None)
@given(st.binary(max_size=120))
def test_any_bytes_give_packet_or_packet_error(data: bytes) -> None:
    try:
        packet = decode(data)
    except PacketError as err:
        assert err.reason in PacketError.REASONS
    else:
        assert packet.pack() == data


@settings(max_examples=500, deadline=None)
@given(
    st.sampled_from([1, 3, 45, 71, 565, 601, 602, 603, 604, 605, 606, 607, 608]),
    st.binary(min_size=0, max_size=80),
)
def test_framed_garbage_never_crashes(type_id: int, body: bytes) -> None:
    """Right Length and CRC, random fields: only PacketError may come out."""
    width = 16 if type_id in (1, 3, 45, 71) else 32
    if width == 16:
        head = struct.pack("<HH", 4 + len(body) + 2, type_id) + body
        data = head + struct.pack("<H", crc16(head))
    else:
        body = body[: len(body) // 4 * 4]
        head = struct.pack("<II", 8 + len(body) + 4, type_id) + body
        data = head + struct.pack("<I", crc16(head))
    with contextlib.suppress(PacketError):
        decode(data)


@given(
    st.lists(
        st.tuples(
            st.integers(0, 2**32 - 1),
            *(st.integers(-(2**31), 2**31 - 1) for _ in range(4)),
            st.integers(0, 2**31 - 1),
        ),
        max_size=20,
    ),
    st.integers(0, 2**32 - 1),
)
def test_waypoints_round_trip(items: list[tuple[int, ...]], ts: int) -> None:
    packet = Waypoints.from_raw(len(items), *(v for item in items for v in item), ts)
    data = packet.pack()
    assert len(data) == 20 + 24 * len(items)
    assert decode(data) == packet
    assert decode(data).raw() == packet.raw()


def test_physical_units_and_truncation() -> None:
    # WRENCH truncates toward zero, as the seed's wrench builder does
    assert Wrench(1.0000009, -1.0000009, 0, 0, 0, 0, 0, 0).raw()[:2] == (1000000, -1000000)
    # but values that came off the wire pack back to the same integer
    for raw in (290000, 1, -1, 17600000, -17600000, 2**31 - 1, -(2**31)):
        assert Wrench.from_raw(raw, 0, 0, 0, 0, 0, 0, 0).raw()[0] == raw
    assert MInputs(0.0, 0, 0, 0, 0).raw()[0] == 32768
    assert Joystick(512, 512, 512, 512, 0, 0).fields()["axis_a"] == 512
    assert CInputs.from_servos([2048] * 8 + [4096], 3).servos[-1] == 4096
    assert Omega(512, 0, 1024, 0).pack()[4:6] == b"\x00\x02"
    assert Pose(1, 2, 3, 0, 0, 0, 0).z_m == 3
    assert EEForce(2, 0, 0, 0, 0).fx_n == 2
    assert MState(0, 0, 0, 0, 1, 0, 0, 0).fx_n == 1
    assert SimCtl(5, 2000, 0).arg == 2000
    assert Waypoints((Waypoint(1, 1, 2, 3, 0, 1.5),), 0).pack()[32:36] == struct.pack("<i", 15000)


def test_timestamp_wrap_and_unwrap() -> None:
    assert ticks_from_ns(6_553_600_000, 16) == 0  # 16-bit ticks wrap every 6.5536 s
    assert ticks_from_ns(123_456_789, 32) == 1234
    unwrap = TimestampUnwrapper(16)
    times = [unwrap.unwrap_ns(t) for t in (65000, 65500, 100, 50, 600)]
    assert times == [6_500_000_000, 6_550_000_000, 6_563_600_000, 6_558_600_000, 6_613_600_000]
    # a datagram from before the wrap arriving late
    assert unwrap.unwrap_ns(65530) == 6_553_000_000


def test_packet_type_dispatch_table_is_complete() -> None:
    assert set(PACKET_CLASSES) == set(PacketType)
    for ptype, cls in PACKET_CLASSES.items():
        assert cls.TYPE is ptype
