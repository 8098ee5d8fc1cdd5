"""The ROS 2 message types of the export and import: the standard ones and ours.

`rosbags` ships the standard definitions (a ROS 2 Humble typestore); the
`airobots_msgs/msg/*` types (every packet raw and decoded) and PX4's
`px4_msgs/msg/VehicleOdometry` are `.msg` files in `airobots/data/msg/`,
registered from their text, so a bag written with them carries their
definitions and any ROS 2 tool can decode it without our package.
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from airobots.codecs import PacketType

MSG_PACKAGES = ("airobots_msgs", "px4_msgs")
VEHICLE_ODOMETRY = "px4_msgs/msg/VehicleOdometry"
RAW_DATAGRAM = "airobots_msgs/msg/RawDatagram"
# packet type -> its decoded message; the rest are named as the codec classes
_DECODED_NAMES = {"WAYPOINTS": "WaypointList", "IMAGE": "ImageFragmentHeader"}


def decoded_msgtype(ptype: PacketType, class_name: str) -> str:
    """The `airobots_msgs/msg/<Name>` type of a decoded packet of `ptype` (codec class name)."""
    return f"airobots_msgs/msg/{_DECODED_NAMES.get(ptype.name, class_name)}"


@cache
def msg_definitions() -> dict[str, str]:
    """`<package>/msg/<Name>` -> `.msg` text of every definition shipped in airobots/data/msg."""
    root = resources.files("airobots") / "data" / "msg"
    out: dict[str, str] = {}
    for package in MSG_PACKAGES:
        for item in sorted((root / package).iterdir(), key=lambda p: p.name):
            if item.name.endswith(".msg"):
                out[f"{package}/msg/{item.name[:-4]}"] = item.read_text(encoding="utf-8")
    return out


def our_types() -> dict[str, Any]:
    """rosbags field definitions of the shipped types, ready for `Typestore.register`."""
    types: dict[str, Any] = {}
    for name, text in msg_definitions().items():
        types.update(get_types_from_msg(text, name))
    return types


@cache
def typestore() -> Any:
    """A ROS 2 Humble typestore with airobots_msgs and px4_msgs registered (shared, read-only)."""
    store = get_typestore(Stores.ROS2_HUMBLE)
    store.register(our_types())
    return store
