"""Malformed datagrams, built inline with struct.pack: each rejected with its reason."""

from __future__ import annotations

import binascii
import struct

import pytest

from airobots.codecs import (
    CInputs,
    ImageFragment,
    Joystick,
    MInputs,
    SimCtl,
    Waypoint,
    Waypoints,
    Wrench,
    decode,
    peek_type,
)
from airobots.errors import AirobotsError, PacketError


def crc(data: bytes) -> bytes:
    return binascii.crc_hqx(data, 0xFFFF).to_bytes(2, "little")


def crc32w(data: bytes) -> bytes:
    return struct.pack("<I", binascii.crc_hqx(data, 0xFFFF))


def joystick(*fields: int, length: int | None = None, type_id: int = 1) -> bytes:
    head = struct.pack("<HH6H", length or 18, type_id, *fields)
    return head + crc(head)


def reason(data: bytes) -> str:
    with pytest.raises(PacketError) as info:
        decode(data)
    assert isinstance(info.value, AirobotsError)
    return info.value.reason


def test_short() -> None:
    assert reason(b"") == "short"
    assert reason(b"\x12\x00\x01") == "short"
    # a 32-bit Length of 6 (second uint16 0) has no room for Type
    assert reason(struct.pack("<HHH", 6, 0, 565)) == "short"


def test_length_mismatch() -> None:
    good = joystick(512, 512, 512, 512, 0, 1)
    assert reason(good + b"\x00") == "length_mismatch"
    assert reason(joystick(512, 512, 512, 512, 0, 1, length=20)) == "length_mismatch"
    wrench = Wrench(0, 0, -1, 0, 0, 0, 0, 0).pack()
    assert reason(wrench[:-1]) == "length_mismatch"


def test_unknown_type() -> None:
    assert reason(joystick(512, 512, 512, 512, 0, 1, type_id=2)) == "unknown_type"
    head = struct.pack("<II", 12, 999)
    assert reason(head + crc32w(head)) == "unknown_type"
    # a 32-bit type id sent in 16-bit framing is unknown there
    head16 = struct.pack("<HH", 6, 565)
    assert reason(head16 + crc(head16)) == "unknown_type"


def test_bad_size_for_type() -> None:
    head = struct.pack("<HH5H", 16, 1, 512, 512, 512, 512, 0)  # JOYSTICK one field short
    assert reason(head + crc(head)) == "bad_size"
    head32 = struct.pack("<II4i", 28, 565, 0, 0, 0, 0)
    assert reason(head32 + crc32w(head32)) == "bad_size"
    wp = struct.pack("<IIIi", 20, 604, 1, 0)  # Count 1 needs 44 bytes
    assert reason(wp + crc32w(wp)) == "bad_size"


def test_bad_crc() -> None:
    good = bytearray(joystick(512, 512, 512, 512, 0, 1))
    good[4] ^= 0x01
    assert reason(bytes(good)) == "bad_crc"
    wrench = bytearray(Wrench(0, 0, -1, 0, 0, 0, 0, 0).pack())
    wrench[-2] = 1  # upper half of the CRC word must be zero
    assert reason(bytes(wrench)) == "bad_crc"


def test_out_of_range_fields() -> None:
    assert reason(joystick(1025, 512, 512, 512, 0, 1)) == "out_of_range"
    assert reason(joystick(512, 512, 512, 512, 16384, 1)) == "out_of_range"
    head = struct.pack("<HH10H", 26, 3, *([2048] * 8), 4097, 0)
    assert reason(head + crc(head)) == "out_of_range"
    sim = struct.pack("<IIIII", 24, 605, 6, 0, 0)
    assert reason(sim + crc32w(sim)) == "out_of_range"
    wp = struct.pack("<III", 20, 604, 256) + struct.pack("<I", 0)
    assert reason(wp + crc32w(wp)) == "out_of_range"
    image = struct.pack("<11I", 52, 606, 3, 0, 1, 1, 1, 0, 1, 0, 0) + b"\x00" * 4
    assert reason(image + crc32w(image)) == "out_of_range"


def test_message_says_expected_and_got() -> None:
    head = struct.pack("<HH5H", 16, 1, 512, 512, 512, 512, 0)
    with pytest.raises(PacketError, match="JOYSTICK needs 18 bytes, got 16"):
        decode(head + crc(head))
    with pytest.raises(PacketError, match=r"axis_a must be 0..1024, got 2000"):
        Joystick(2000, 512, 512, 512, 0, 0).pack()
    with pytest.raises(PacketError, match=r"tau1_nm must be -3.2768..3.2767 N m, got 4"):
        MInputs(4.0, 0, 0, 0, 0).pack()


def test_pack_rejects_unencodable_values() -> None:
    for bad in (float("nan"), float("inf"), 3000.0):
        with pytest.raises(PacketError) as info:
            Wrench(bad, 0, 0, 0, 0, 0, 0, 0).pack()
        assert info.value.reason == "out_of_range"
    with pytest.raises(PacketError):
        CInputs(*([2048] * 8), -1, 0).pack()
    with pytest.raises(PacketError):
        SimCtl(0, 0, 0).pack()
    with pytest.raises(PacketError):
        Waypoints(tuple(Waypoint(i, 0, 0, 0, 0, 0) for i in range(256)), 0).pack()
    with pytest.raises(PacketError):
        ImageFragment(0, 0, 1, 1, 1, 1, 1, 0, 0, b"").pack()  # FragIndex >= FragCount


def test_peek_type() -> None:
    assert peek_type(Wrench(0, 0, 0, 0, 0, 0, 0, 0).pack()) is not None
    assert peek_type(b"\x00") is None
