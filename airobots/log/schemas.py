"""Protobuf schemas of the log: AIRobots packets built from the codecs, foxglove.* from the wheel.

No protoc: the `airobots/packets.proto` file descriptor is assembled here from
the codec classes' wire-field tables, so a field added to a packet shows up
in the log's schema without anyone editing a .proto file.

Every scalar field of a decoded packet is a `double` (physical fields) or an
`sfixed64` (counts, timestamp), both 64-bit fixed wire types. A decoded
message therefore has one fixed layout per packet type (tag byte + 8 bytes a
field), and a whole batch of them is encoded with one numpy assignment
instead of a protobuf call per message.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.Log_pb2 import Log
from foxglove_schemas_protobuf.PoseInFrame_pb2 import PoseInFrame
from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from google.protobuf.message import Message

from airobots.codecs import PACKET_CLASSES, PacketType, record_dtype
from airobots.codecs.facts import PACKET_FACTS
from airobots.codecs.waypoints import Waypoints

PACKAGE = "airobots"
PROTO_FILE = "airobots/packets.proto"
RAW_DATAGRAM = "airobots.RawDatagram"
WAYPOINT_LIST = "airobots.WaypointList"

_F = descriptor_pb2.FieldDescriptorProto

# message name of each packet type's decoded channel
MESSAGE_NAMES: dict[PacketType, str] = {
    t: f.message for t, f in PACKET_FACTS.items() if f.message is not None
}

# RawDatagram field numbers, hand-encoded on the hot path in layout.py
RAW_FIELDS: tuple[tuple[str, int], ...] = (
    ("data", _F.TYPE_BYTES),
    ("receive_time_ns", _F.TYPE_FIXED64),
    ("src_host", _F.TYPE_STRING),
    ("src_port", _F.TYPE_UINT32),
    ("dst_host", _F.TYPE_STRING),
    ("dst_port", _F.TYPE_UINT32),
    ("valid", _F.TYPE_BOOL),
    ("reject_reason", _F.TYPE_STRING),
    ("direction", _F.TYPE_STRING),
    ("packet_type", _F.TYPE_STRING),
)


def _message(
    name: str, cols: Sequence[tuple[str, Any, str | None, bool]]
) -> descriptor_pb2.DescriptorProto:
    msg = descriptor_pb2.DescriptorProto(name=name)
    for number, (fname, ftype, type_name, repeated) in enumerate(cols, start=1):
        field = msg.field.add(name=fname, number=number, type=ftype)
        field.label = _F.LABEL_REPEATED if repeated else _F.LABEL_OPTIONAL
        if type_name:
            field.type_name = type_name
    return msg


def _scalar_cols(ptype: PacketType) -> list[tuple[str, Any, str | None, bool]]:
    dtype = record_dtype(ptype)
    assert dtype.names is not None
    return [
        (n, _F.TYPE_DOUBLE if dtype[n].kind == "f" else _F.TYPE_SFIXED64, None, False)
        for n in dtype.names
    ]


@functools.cache
def packets_file() -> descriptor_pb2.FileDescriptorProto:
    """The `airobots/packets.proto` descriptor: every decoded packet, RawDatagram, WaypointList."""
    fdp = descriptor_pb2.FileDescriptorProto(name=PROTO_FILE, package=PACKAGE, syntax="proto3")
    for ptype, name in MESSAGE_NAMES.items():
        fdp.message_type.append(_message(name, _scalar_cols(ptype)))
    fdp.message_type.append(_message("RawDatagram", [(n, t, None, False) for n, t in RAW_FIELDS]))
    wp_dtype = record_dtype(PacketType.WAYPOINTS)
    assert wp_dtype.names is not None
    wp_cols = [
        (n, _F.TYPE_DOUBLE if wp_dtype[n].kind == "f" else _F.TYPE_SFIXED64, None, False)
        for n in wp_dtype.names
        if n not in ("count", "timestamp")
    ]
    fdp.message_type.append(_message("Waypoint", wp_cols))
    fdp.message_type.append(
        _message(
            "WaypointList",
            [
                ("waypoints", _F.TYPE_MESSAGE, ".airobots.Waypoint", True),
                ("timestamp", _F.TYPE_SFIXED64, None, False),
            ],
        )
    )
    return fdp


@functools.cache
def _pool() -> descriptor_pool.DescriptorPool:
    pool = descriptor_pool.DescriptorPool()
    pool.Add(packets_file())
    return pool


@functools.cache
def message_class(full_name: str) -> type[Message]:
    """The Python class of an `airobots.*` message (e.g. 'airobots.Wrench')."""
    return message_factory.GetMessageClass(_pool().FindMessageTypeByName(full_name))


def packet_message_name(ptype: PacketType) -> str:
    """Full protobuf name of the decoded message of a packet type."""
    if ptype == PacketType.WAYPOINTS:
        return WAYPOINT_LIST
    return f"{PACKAGE}.{MESSAGE_NAMES[ptype]}"


@dataclass(frozen=True)
class SchemaBlob:
    """What an MCAP Schema record needs."""

    name: str
    encoding: str
    data: bytes


def _file_set_of(fdp: descriptor_pb2.FileDescriptorProto) -> bytes:
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.append(fdp)
    return fds.SerializeToString()


def _foxglove_set(cls: Any) -> bytes:
    from mcap_protobuf.schema import build_file_descriptor_set

    return build_file_descriptor_set(cls).SerializeToString()


FOXGLOVE_CLASSES: dict[str, Any] = {
    "foxglove.PoseInFrame": PoseInFrame,
    "foxglove.PosesInFrame": PosesInFrame,
    "foxglove.FrameTransform": FrameTransform,
    "foxglove.RawImage": RawImage,
    "foxglove.CompressedImage": CompressedImage,
    "foxglove.Log": Log,
    "foxglove.SceneUpdate": SceneUpdate,  # recorder.scene_geometry
}


@functools.cache
def schema_blob(full_name: str) -> SchemaBlob:
    """The protobuf schema record of an `airobots.*` or `foxglove.*` message."""
    if full_name in FOXGLOVE_CLASSES:
        return SchemaBlob(full_name, "protobuf", _foxglove_set(FOXGLOVE_CLASSES[full_name]))
    if full_name.startswith(PACKAGE + "."):
        _pool().FindMessageTypeByName(full_name)  # fail early on a typo
        return SchemaBlob(full_name, "protobuf", _file_set_of(packets_file()))
    raise KeyError(f"no schema named {full_name!r}")


def decode_message(full_name: str, data: bytes) -> Message:
    """Parse a message of any schema this module knows."""
    cls: Any = FOXGLOVE_CLASSES.get(full_name) or message_class(full_name)
    msg: Message = cls()
    msg.ParseFromString(data)
    return msg


class FixedLayout:
    """Vector encoder of one packet type's decoded message: records -> message bytes."""

    def __init__(self, ptype: PacketType) -> None:
        dtype = record_dtype(ptype)
        assert dtype.names is not None
        self.names = dtype.names
        cols: list[tuple[str, str]] = []
        self._tags: list[tuple[str, int]] = []
        for number, name in enumerate(self.names, start=1):
            if number >= 16:
                raise ValueError(f"{ptype.name}: more than 15 fields do not fit one tag byte")
            cols.append((f"t{number}", "u1"))
            cols.append((name, "<f8" if dtype[name].kind == "f" else "<i8"))
            self._tags.append((f"t{number}", (number << 3) | 1))  # wire type 1: 64-bit
        self.dtype = np.dtype(cols)
        self.size = self.dtype.itemsize

    def encode(self, records: np.ndarray) -> list[bytes]:
        """One serialized message per record (fields in physical units)."""
        out = np.empty(len(records), dtype=self.dtype)
        for tag_name, tag in self._tags:
            out[tag_name] = tag
        for name in self.names:
            out[name] = records[name]
        blob = out.tobytes()
        size = self.size
        return [blob[i : i + size] for i in range(0, len(blob), size)]


@functools.cache
def fixed_layout(ptype: PacketType) -> FixedLayout:
    """The cached vector encoder of a fixed-size packet type (not WAYPOINTS)."""
    return FixedLayout(ptype)


def waypoints_message(packet: Waypoints) -> bytes:
    """Serialized `airobots.WaypointList` of one WAYPOINTS packet."""
    cls: Any = message_class(WAYPOINT_LIST)
    msg = cls(timestamp=packet.timestamp)
    for wp in packet.waypoints:
        msg.waypoints.add(
            id=wp.id, x_m=wp.x_m, y_m=wp.y_m, z_m=wp.z_m, yaw_rad=wp.yaw_rad, hold_s=wp.hold_s
        )
    out: bytes = msg.SerializeToString()
    return out


assert set(MESSAGE_NAMES) | {PacketType.WAYPOINTS} == set(PACKET_CLASSES)
