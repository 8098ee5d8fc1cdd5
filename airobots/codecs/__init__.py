"""bytes <-> typed AIRobots packets: framing, CRC, ranges, images, batch decode. No I/O."""

from airobots.codecs.batch import Batch, decode_batch, decode_rows, record_dtype
from airobots.codecs.buttons import Button, ButtonEdges, button_action
from airobots.codecs.crc import CRC_CHECK_VALUE, crc16
from airobots.codecs.dispatch import PACKET_CLASSES, decode, encode, packet_class, peek_type
from airobots.codecs.facts import PACKET_FACTS, PacketFacts
from airobots.codecs.images import (
    CAMERA_NAMES,
    MAX_PAYLOAD,
    Frame,
    FrameAssembler,
    ImageFragment,
    fragment_frame,
    frame_limit_bytes,
)
from airobots.codecs.packets import (
    CInputs,
    EEForce,
    FixedPacket,
    Haptic,
    HapticDev,
    Joystick,
    MInputs,
    MState,
    Omega,
    Packet,
    Pose,
    Reference,
    SimCtl,
    Wrench,
)
from airobots.codecs.phases import phase_code, phase_name
from airobots.codecs.ports import DEFAULT_HOST, DEFAULT_PORTS, Ports
from airobots.codecs.rejects import RejectCounter
from airobots.codecs.timestamps import TICK_NS, TimestampUnwrapper, ticks_from_ns
from airobots.codecs.types import Encoding, PacketType, SimCommand
from airobots.codecs.waypoints import Waypoint, Waypoints

__all__ = [
    "CAMERA_NAMES",
    "CRC_CHECK_VALUE",
    "DEFAULT_HOST",
    "DEFAULT_PORTS",
    "MAX_PAYLOAD",
    "PACKET_CLASSES",
    "PACKET_FACTS",
    "TICK_NS",
    "Batch",
    "Button",
    "ButtonEdges",
    "CInputs",
    "EEForce",
    "Encoding",
    "FixedPacket",
    "Frame",
    "FrameAssembler",
    "Haptic",
    "HapticDev",
    "ImageFragment",
    "Joystick",
    "MInputs",
    "MState",
    "Omega",
    "Packet",
    "PacketFacts",
    "PacketType",
    "Ports",
    "Pose",
    "Reference",
    "RejectCounter",
    "SimCommand",
    "SimCtl",
    "TimestampUnwrapper",
    "Waypoint",
    "Waypoints",
    "Wrench",
    "button_action",
    "crc16",
    "decode",
    "decode_batch",
    "decode_rows",
    "encode",
    "fragment_frame",
    "frame_limit_bytes",
    "packet_class",
    "peek_type",
    "phase_code",
    "phase_name",
    "record_dtype",
    "ticks_from_ns",
]
