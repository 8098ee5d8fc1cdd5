"""The ROS 2 message types of the export and import: the standard ones and ours.

`rosbags` ships the standard definitions (a ROS 2 Humble typestore); the
`airobots_msgs/msg/*` types (every packet raw and decoded) and PX4's
`px4_msgs/msg/VehicleOdometry` are `.msg` files in `airobots/data/msg/`,
registered from their text, so a bag written with them carries their
definitions and any ROS 2 tool can decode it without our package.
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from airobots.codecs import PACKET_CLASSES, PacketType, Waypoint

MSG_PACKAGES = ("airobots_msgs", "px4_msgs")
VEHICLE_ODOMETRY = "px4_msgs/msg/VehicleOdometry"
RAW_DATAGRAM = "airobots_msgs/msg/RawDatagram"
# packet type -> its decoded message; the rest are named as the codec classes
_DECODED_NAMES = {"WAYPOINTS": "WaypointList", "IMAGE": "ImageFragmentHeader"}


def decoded_msgtype(ptype: PacketType, class_name: str) -> str:
    """The `airobots_msgs/msg/<Name>` type of a decoded packet of `ptype` (codec class name)."""
    return f"airobots_msgs/msg/{_DECODED_NAMES.get(ptype.name, class_name)}"


def _kind(hint: Any) -> str:
    return {float: "float64", int: "int64"}.get(hint, "airobots_msgs/Waypoint[]")


def decoded_msg_text(ptype: PacketType) -> str:
    """The `.msg` text of `ptype`'s decoded message, built from its codec dataclass: a
    header, then the fields (float -> float64, int -> int64, waypoints -> Waypoint[])."""
    cls = PACKET_CLASSES[ptype]
    hints = typing.get_type_hints(cls)
    doc = (cls.__doc__ or "").strip().splitlines()[0]
    lines = [
        f"# {ptype.name} ({int(ptype)}) decoded: {doc}",
        "# Fields as the codec names them, in physical units (N, N m, m, rad, s); counts stay"
        " counts.",
        "# header.stamp: the datagram's receive time (the log's time); timestamp: the wire's"
        " 1e-4 s ticks.",
        "std_msgs/Header header",
    ]
    for f in dataclasses.fields(cls):  # type: ignore[arg-type]
        if f.name != "payload":  # IMAGE's pixels go to sensor_msgs/Image
            lines.append(f"{_kind(hints[f.name])} {f.name}")
    return "\n".join(lines) + "\n"


def waypoint_msg_text() -> str:
    """The `.msg` text of one WAYPOINTS item."""
    hints = typing.get_type_hints(Waypoint)
    lines = ["# One released waypoint of WAYPOINTS: NED position (m), yaw (rad), hold (s)."]
    lines += [f"{_kind(hints[f.name])} {f.name}" for f in dataclasses.fields(Waypoint)]
    return "\n".join(lines) + "\n"


def write_decoded_msgs(folder: Path) -> list[Path]:
    """Write the decoded messages' `.msg` files of every packet type into `folder`
    (airobots/data/msg/airobots_msgs); returns the files written."""
    written = []
    for ptype in PacketType:
        name = decoded_msgtype(ptype, PACKET_CLASSES[ptype].__name__).rsplit("/", 1)[-1]
        path = folder / f"{name}.msg"
        path.write_text(decoded_msg_text(ptype), encoding="utf-8")
        written.append(path)
    path = folder / "Waypoint.msg"
    path.write_text(waypoint_msg_text(), encoding="utf-8")
    return [*written, path]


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


if __name__ == "__main__":  # python -m airobots.recorder.ros2_types: after a new packet type
    here = Path(__file__).resolve().parents[1] / "data" / "msg" / "airobots_msgs"
    for p in write_decoded_msgs(Path(sys.argv[1]) if len(sys.argv) > 1 else here):
        print(p)
