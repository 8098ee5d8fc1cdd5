"""Batch decoding agrees with the single-packet decoder and names rejections."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from airobots.codecs import (
    PACKET_CLASSES,
    FixedPacket,
    Joystick,
    MInputs,
    PacketType,
    Waypoint,
    Waypoints,
    Wrench,
    decode_batch,
    fragment_frame,
)
from airobots.codecs.crc import crc16, crc16_rows

FIXED = [cls for cls in PACKET_CLASSES.values() if issubclass(cls, FixedPacket)]


@settings(max_examples=60, deadline=None)
@given(
    st.sampled_from(FIXED).flatmap(
        lambda cls: st.tuples(
            st.just(cls),
            st.lists(
                st.tuples(*(st.integers(s.lo, s.hi) for s in cls.WIRE)), min_size=1, max_size=30
            ),
        )
    )
)
def test_batch_equals_single_decode(case: tuple[type[FixedPacket], list[tuple[int, ...]]]) -> None:
    cls, raws = case
    packets = [cls.from_raw(*raw) for raw in raws]
    batch = decode_batch(cls.TYPE, [p.pack() for p in packets])
    assert batch.rejected == {}
    assert list(batch.index) == list(range(len(packets)))
    for record, packet in zip(batch.records, packets, strict=True):
        assert tuple(record.tolist()) == tuple(packet.fields().values())


def test_batch_rejections_by_reason() -> None:
    good = Wrench(0.5, 0, -17.6, 0, 0, 0.01, 8, 100).pack()
    bad_crc = bytearray(good)
    bad_crc[8] ^= 1
    datagrams = [good, bytes(bad_crc), good[:-1], Joystick(512, 512, 512, 512, 0, 0).pack(), good]
    batch = decode_batch(PacketType.WRENCH, datagrams)
    assert list(batch.index) == [0, 4]
    assert batch.rejected == {"bad_crc": 1, "length_mismatch": 1, "unknown_type": 1}
    assert batch.records["fz_n"].tolist() == [-17.6, -17.6]
    assert batch.records["buttons"].dtype == np.int64


def test_batch_minputs_offsets() -> None:
    packets = [MInputs(0.1 * i, -0.2, 0, 0, i).pack() for i in range(10)]
    batch = decode_batch(PacketType.MINPUTS, packets)
    assert np.allclose(batch.records["tau1_nm"], [0.1 * i for i in range(10)], atol=1e-4)


def test_batch_variable_types() -> None:
    wps = Waypoints((Waypoint(1, 1, 0, -1, 0, 2), Waypoint(2, 2, 0, -1, 0, 0)), 5).pack()
    batch = decode_batch(PacketType.WAYPOINTS, [wps, b"\x00"])
    assert batch.records["id"].tolist() == [1, 2] and batch.index.tolist() == [0, 0]
    assert batch.rejected == {"short": 1}
    frags = [f.pack() for f in fragment_frame(0, 3, 8, 8, bytes(256), 9, max_payload=100)]
    images = decode_batch(PacketType.IMAGE, frags)
    assert images.records["frag_index"].tolist() == [0, 1, 2]


def test_vector_crc_matches_scalar() -> None:
    rows = np.random.default_rng(1).integers(0, 256, size=(200, 43), dtype=np.uint8)
    for length in (43, 40, 1):
        crcs = crc16_rows(rows[:, :length])
        assert [int(c) for c in crcs] == [crc16(r[:length].tobytes()) for r in rows]


def test_batch_with_nothing_of_the_right_size() -> None:
    empty = decode_batch(PacketType.WRENCH, [])
    assert len(empty) == 0 and empty.rejected == {}
    none_fit = decode_batch(PacketType.WRENCH, [b"12", Joystick(512, 512, 512, 512, 0, 0).pack()])
    assert len(none_fit) == 0 and none_fit.rejected == {"short": 1, "unknown_type": 1}
    assert none_fit.records.dtype.names is not None and "fz_n" in none_fit.records.dtype.names
