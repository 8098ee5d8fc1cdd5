"""One dispatch table from type id to packet class; decode any datagram."""

from __future__ import annotations

from airobots.codecs.images import ImageFragment
from airobots.codecs.packets import (
    CInputs,
    EEForce,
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
    check_frame,
)
from airobots.codecs.types import PacketType
from airobots.codecs.waypoints import Waypoints
from airobots.errors import PacketError

PACKET_CLASSES: dict[PacketType, type[Packet]] = {
    PacketType.JOYSTICK: Joystick,
    PacketType.WRENCH: Wrench,
    PacketType.CINPUTS: CInputs,
    PacketType.OMEGA: Omega,
    PacketType.MINPUTS: MInputs,
    PacketType.POSE: Pose,
    PacketType.EEFORCE: EEForce,
    PacketType.MSTATE: MState,
    PacketType.WAYPOINTS: Waypoints,
    PacketType.SIMCTL: SimCtl,
    PacketType.IMAGE: ImageFragment,
    PacketType.HAPTIC: Haptic,
    PacketType.HAPTICDEV: HapticDev,
    PacketType.REFERENCE: Reference,
}
_BY_ID: dict[int, type[Packet]] = {int(k): v for k, v in PACKET_CLASSES.items()}
_BY_NAME: dict[str, type[Packet]] = {k.name: v for k, v in PACKET_CLASSES.items()}


def decode(data: bytes | bytearray | memoryview) -> Packet:
    """Any datagram -> its typed packet; raises PacketError (never anything else)."""
    try:
        _, type_id = check_frame(data)
        return _BY_ID[type_id].unpack(data)
    except PacketError:
        raise
    except Exception as err:  # a bug must still surface as a rejection, not a crash
        raise PacketError("bad_size", f"undecodable datagram: {err}") from err


def encode(packet: Packet) -> bytes:
    """The datagram bytes of a packet."""
    return packet.pack()


def peek_type(data: bytes | bytearray | memoryview) -> PacketType | None:
    """The packet type a datagram claims, from its framing alone, or None."""
    try:
        _, type_id = check_frame(data)
    except PacketError:
        return None
    return PacketType(type_id)


def packet_class(name_or_id: str | int) -> type[Packet]:
    """Packet class by type name (case-insensitive) or id; PacketError if unknown."""
    if isinstance(name_or_id, int):
        cls = _BY_ID.get(name_or_id)
    else:
        text = name_or_id.strip()
        cls = _BY_ID.get(int(text)) if text.isdigit() else _BY_NAME.get(text.upper())
    if cls is None:
        names = ", ".join(_BY_NAME)
        raise PacketError(
            "unknown_type", f"unknown packet type {name_or_id!r}; expected one of {names}"
        )
    return cls
