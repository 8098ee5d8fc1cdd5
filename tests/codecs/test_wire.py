"""Packet.wire(): the datagram bytes and the receiver's packet, as pack() then decode."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from airobots.codecs import Pose, Waypoint, Waypoints, Wrench, decode
from airobots.errors import PacketError

VECTORS = json.loads(
    (Path(__file__).resolve().parents[1] / "golden" / "packet_vectors.json").read_text()
)["vectors"]


@pytest.mark.parametrize("vector", VECTORS, ids=[v["type"] for v in VECTORS])
def test_wire_is_pack_then_decode(vector: dict[str, object]) -> None:
    packet = decode(bytes.fromhex(str(vector["hex"])))
    data, received = packet.wire()
    assert data == packet.pack() == bytes.fromhex(str(vector["hex"]))
    assert received == decode(data) and type(received) is type(packet)


def test_wire_quantises_as_the_receiver_does() -> None:
    sent = Pose(1.23456789, -0.5, -1.0, 0.1, -0.2, math.pi, 4321)
    data, received = sent.wire()
    assert received == decode(data) != sent
    assert received.x_m == 1.234567  # micrometres on the wire, truncated toward zero
    # a value that came off the wire packs back to the same integer
    assert received.wire() == (data, received)


def test_wire_of_a_variable_size_packet() -> None:
    sent = Waypoints((Waypoint(1, 0.5, -0.25, -1.0, 0.3, 2.0),), 77)
    data, received = sent.wire()
    assert data == sent.pack() and received == decode(data)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e30])
def test_wire_refuses_what_pack_refuses(bad: float) -> None:
    packet = Wrench(bad, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 1)
    with pytest.raises(PacketError) as err:
        packet.wire()
    assert err.value.reason == "out_of_range"
    with pytest.raises(PacketError):
        packet.pack()
