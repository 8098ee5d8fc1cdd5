"""The shipped .msg definitions: one per packet type, fields as the codec's, registered."""

from __future__ import annotations

import dataclasses
import typing

from airobots.codecs import PACKET_CLASSES, PacketType, Waypoint
from airobots.recorder.ros2_types import (
    decoded_msg_text,
    decoded_msgtype,
    msg_definitions,
    typestore,
    waypoint_msg_text,
)


def _fields(text: str) -> list[tuple[str, str]]:
    rows = [line.split("#")[0].split() for line in text.splitlines()]
    return [(r[0], r[1]) for r in rows if len(r) == 2 and "=" not in r[1]]


def test_every_packet_type_has_a_decoded_message_with_the_codec_fields() -> None:
    defs = msg_definitions()
    for ptype in PacketType:
        cls = PACKET_CLASSES[ptype]
        name = decoded_msgtype(ptype, cls.__name__)
        assert name in defs, f"no .msg for {ptype.name}: python -m airobots.recorder.ros2_types"
        assert defs[name] == decoded_msg_text(ptype), "python -m airobots.recorder.ros2_types"
        hints = typing.get_type_hints(cls)
        want = [("std_msgs/Header", "header")]
        for f in dataclasses.fields(cls):
            if f.name == "payload":  # IMAGE's pixels go to sensor_msgs/Image
                continue
            kind = {float: "float64", int: "int64"}.get(hints[f.name], "airobots_msgs/Waypoint[]")
            want.append((kind, f.name))
        assert _fields(defs[name]) == want, name
    wp = [
        (("float64" if t is float else "int64"), n)
        for n, t in typing.get_type_hints(Waypoint).items()
    ]
    assert _fields(defs["airobots_msgs/msg/Waypoint"]) == wp
    assert defs["airobots_msgs/msg/Waypoint"] == waypoint_msg_text()


def test_the_typestore_registers_ours_and_px4s_with_ros2_definitions() -> None:
    store = typestore()
    for name in msg_definitions():
        assert name in store.types
    text, _ = store.generate_msgdef("airobots_msgs/msg/WaypointList", ros_version=2)
    assert "MSG: airobots_msgs/Waypoint" in text and "builtin_interfaces/Time stamp" in text
    odo = store.types["px4_msgs/msg/VehicleOdometry"]
    assert odo.POSE_FRAME_NED == 1
