"""`build_packet`: packets from FIELD=VALUE texts (what `airobots encode` and `send` take)."""

from __future__ import annotations

import pytest

from airobots.codecs import Waypoints, Wrench
from airobots.codecs.text import build_packet
from airobots.errors import PacketError


def test_fields_in_physical_units_and_neutral_defaults() -> None:
    packet = build_packet("WRENCH", ["fz=-20.5", "tau_z_nm=0.1"], timestamp_ticks=7)
    assert packet == Wrench(0.0, 0.0, -20.5, 0.0, 0.0, 0.1, 0, 7)


def test_a_field_given_twice_is_refused_not_overwritten() -> None:
    with pytest.raises(PacketError, match="fz_n is given twice") as info:
        build_packet("WRENCH", ["fz=1", "fz=2"])
    assert info.value.reason == "out_of_range"


def test_waypoints_repeat_one_per_waypoint() -> None:
    packet = build_packet("WAYPOINTS", ["wp=1,1,2,-1,0,0", "wp=2,3,4,-1,0.5,2"])
    assert isinstance(packet, Waypoints)
    assert [w.id for w in packet.waypoints] == [1, 2]
