"""The one table of per-packet facts agrees with the packet classes, the ports and the log."""

from __future__ import annotations

import struct

import pytest

from airobots.codecs import (
    DEFAULT_PORTS,
    PACKET_CLASSES,
    PACKET_FACTS,
    PacketType,
    Ports,
    peek_type,
)
from airobots.log import layout, schemas


def test_every_packet_type_has_facts_and_a_class() -> None:
    assert set(PACKET_FACTS) == set(PacketType) == set(PACKET_CLASSES)


@pytest.mark.parametrize("ptype", list(PacketType), ids=lambda t: t.name)
def test_the_class_width_is_the_table_width(ptype: PacketType) -> None:
    cls = PACKET_CLASSES[ptype]
    assert ptype == cls.TYPE
    assert PACKET_FACTS[ptype].width == cls.WIDTH


def test_framing_reads_the_table_width() -> None:
    # a 16-bit frame claiming a 32-bit type id is not recognised, and the other way round
    assert peek_type(struct.pack("<HHH", 6, int(PacketType.WRENCH), 0)) is None
    assert peek_type(struct.pack("<HHII", 12, 0, int(PacketType.OMEGA), 0)) is None


def test_ports_and_directions_are_the_protocol_ones() -> None:
    f = PACKET_FACTS
    assert f[PacketType.WRENCH].port_of(DEFAULT_PORTS) == 9020
    assert f[PacketType.POSE].port_of(DEFAULT_PORTS.with_offset(100)) == 9130
    assert f[PacketType.MSTATE].port_of(Ports()) == 9031
    assert f[PacketType.IMAGE].port_of(Ports()) == 9040
    assert {t for t, x in f.items() if x.direction == layout.OUT} == {
        PacketType.POSE,
        PacketType.OMEGA,
        PacketType.MSTATE,
        PacketType.WAYPOINTS,
        PacketType.IMAGE,
        PacketType.HAPTIC,  # ground station -> haptic device driver
    }
    assert {t: x.direction for t, x in f.items()} == layout.NOMINAL_DIRECTION


def test_decoded_channel_names_come_from_the_table() -> None:
    assert schemas.MESSAGE_NAMES[PacketType.WRENCH] == "Wrench"
    assert PacketType.WAYPOINTS not in schemas.MESSAGE_NAMES  # its own WaypointList
    assert PACKET_FACTS[PacketType.OMEGA].timestamp_span == 1 << 16
