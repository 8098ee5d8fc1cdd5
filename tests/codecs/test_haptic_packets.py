"""HAPTIC (607) and HAPTICDEV (608): layout, ranges, malformed datagrams, batch decode."""

from __future__ import annotations

import binascii
import struct

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from airobots.codecs import (
    DEFAULT_PORTS,
    Haptic,
    HapticDev,
    PacketType,
    decode,
    decode_batch,
    packet_class,
)
from airobots.errors import PacketError


def p32(type_id: int, *fields: int, fmt: str = "3i2I") -> bytes:
    head = struct.pack(f"<II{fmt}", 32, type_id, *fields)
    return head + struct.pack("<I", binascii.crc_hqx(head, 0xFFFF))


def reason(data: bytes) -> str:
    with pytest.raises(PacketError) as info:
        decode(data)
    return info.value.reason


def test_sizes_ports_and_names() -> None:
    assert Haptic.SIZE == HapticDev.SIZE == 32
    assert (DEFAULT_PORTS.haptic, DEFAULT_PORTS.hapticdev) == (9050, 9011)
    assert packet_class("haptic") is Haptic and packet_class(608) is HapticDev
    assert Haptic.units() == {
        "fx_n": "N",
        "fy_n": "N",
        "fz_n": "N",
        "contact": "flag",
        "timestamp": "1e-4 s",
    }


def test_contact_is_zero_or_one() -> None:
    assert decode(p32(607, -1, 0, 0, 1, 0)) == Haptic(-1e-6, 0.0, 0.0, 1, 0)
    assert reason(p32(607, 0, 0, 0, 2, 0)) == "out_of_range"
    with pytest.raises(PacketError, match=r"HAPTIC contact must be 0\.\.1, got 2"):
        Haptic(0.0, 0.0, 0.0, 2, 0).pack()


def test_buttons_bounded_like_the_joypad() -> None:
    assert decode(p32(608, 0, 0, 0, 16383, 7)).buttons == 16383  # type: ignore[attr-defined]
    assert reason(p32(608, 0, 0, 0, 16384, 7)) == "out_of_range"


def test_malformed() -> None:
    good = Haptic(-2.0, 0.0, 0.0, 1, 5).pack()
    assert reason(good[:-4]) == "length_mismatch"
    bad_crc = good[:-4] + struct.pack("<I", (int.from_bytes(good[-4:], "little") + 1) & 0xFFFF)
    assert reason(bad_crc) == "bad_crc"
    # a HAPTICDEV header on a datagram of another size
    head = struct.pack("<II5iI", 36, 608, 0, 0, 0, 0, 0, 0)
    assert reason(head + struct.pack("<I", binascii.crc_hqx(head, 0xFFFF))) == "bad_size"
    with pytest.raises(PacketError, match="not a finite number"):
        HapticDev(float("nan"), 0.0, 0.0, 0, 0).pack()
    with pytest.raises(PacketError, match=r"must be"):
        Haptic(3000.0, 0.0, 0.0, 0, 0).pack()  # past the int32 micro-newton range


@given(
    st.integers(-(2**31), 2**31 - 1),
    st.integers(-(2**31), 2**31 - 1),
    st.integers(-(2**31), 2**31 - 1),
    st.integers(0, 16383),
    st.integers(0, 2**32 - 1),
)
def test_hapticdev_round_trip(px: int, py: int, pz: int, buttons: int, ts: int) -> None:
    packet = HapticDev.from_raw(px, py, pz, buttons, ts)
    data = packet.pack()
    assert data == p32(608, px, py, pz, buttons, ts)
    assert decode(data) == packet and HapticDev(**packet.fields()).pack() == data


def test_batch_decode_matches_single_and_counts_rejects() -> None:
    good = [Haptic(-0.001 * k, 0.0, 0.5, k % 2, k).pack() for k in range(50)]
    bad = p32(607, 0, 0, 0, 3, 0)
    batch = decode_batch(PacketType.HAPTIC, [*good, bad, good[0][:-1]])
    assert len(batch) == 50 and batch.rejected == {"out_of_range": 1, "length_mismatch": 1}
    assert np.array_equal(batch.records["contact"], np.arange(50) % 2)
    assert batch.records["fx_n"].tolist() == [decode(g).fx_n for g in good]  # type: ignore[attr-defined]
