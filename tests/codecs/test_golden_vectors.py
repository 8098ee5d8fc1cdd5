"""The codec against byte vectors typed in from PROTOCOL.md (tests/golden/packet_vectors.json)."""

from __future__ import annotations

import binascii
import json
from pathlib import Path

import pytest

from airobots.codecs import (
    CRC_CHECK_VALUE,
    ImageFragment,
    PacketType,
    Waypoint,
    Waypoints,
    crc16,
    decode,
    packet_class,
)

VECTORS = json.loads((Path(__file__).parents[1] / "golden" / "packet_vectors.json").read_text())


def test_crc_check_value() -> None:
    assert crc16(b"123456789") == CRC_CHECK_VALUE == 0x29B1
    assert binascii.crc_hqx(b"123456789", 0xFFFF) == 0x29B1


def test_every_type_has_a_vector() -> None:
    assert {v["type"] for v in VECTORS["vectors"]} == {t.name for t in PacketType}


@pytest.mark.parametrize("vector", VECTORS["vectors"], ids=lambda v: v["type"])
def test_vector_decodes_and_packs_back(vector: dict) -> None:
    data = bytes.fromhex(vector["hex"])
    assert len(data) == vector["size"]
    packet = decode(data)
    assert packet.TYPE.name == vector["type"]
    expected = dict(vector["fields"])
    if isinstance(packet, Waypoints):
        assert packet.timestamp == expected["timestamp"]
        assert packet.waypoints == tuple(Waypoint(**wp) for wp in expected["waypoints"])
    elif isinstance(packet, ImageFragment):
        assert packet.payload == bytes.fromhex(expected.pop("payload_hex"))
        assert {k: v for k, v in packet.fields().items() if k != "payload"} == expected
    else:
        assert packet.fields() == pytest.approx(expected, abs=0, rel=0)
        # the same packet built from its physical fields packs to the same bytes
        cls = packet_class(vector["type"])
        assert cls(**expected).pack() == data
    assert packet.pack() == data
