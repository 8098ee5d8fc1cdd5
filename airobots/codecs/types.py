"""Packet type ids and SIMCTL commands (PROTOCOL.md tables)."""

from __future__ import annotations

from enum import IntEnum


class PacketType(IntEnum):
    """The Type field of every AIRobots packet."""

    JOYSTICK = 1
    CINPUTS = 3
    OMEGA = 45
    MINPUTS = 71
    WRENCH = 565
    POSE = 601
    EEFORCE = 602
    MSTATE = 603
    WAYPOINTS = 604
    SIMCTL = 605
    IMAGE = 606
    HAPTIC = 607
    HAPTICDEV = 608
    REFERENCE = 609


class SimCommand(IntEnum):
    """SIMCTL Command values."""

    PAUSE = 1
    RESUME = 2
    RESET = 3
    STEP = 4
    SET_RTF = 5


class Encoding(IntEnum):
    """IMAGE Encoding values."""

    RGBA8 = 1
