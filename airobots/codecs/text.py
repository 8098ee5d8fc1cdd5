"""Packets as text and JSON, and packets from `field=value` text (for the CLI and logs)."""

from __future__ import annotations

import math
from dataclasses import fields as dc_fields
from typing import Any

from airobots.codecs.dispatch import packet_class
from airobots.codecs.images import ImageFragment
from airobots.codecs.packets import FixedPacket, Packet
from airobots.codecs.timestamps import TICK_NS
from airobots.codecs.types import PacketType
from airobots.codecs.waypoints import Waypoint, Waypoints
from airobots.errors import PacketError

_UNIT_SUFFIXES = ("_n", "_nm", "_m", "_rad", "_s")

# Neutral values, so that `encode JOYSTICK buttons=8` centres the sticks and
# `encode CINPUTS servo9=2000` keeps the vanes neutral.
_NEUTRAL: dict[PacketType, dict[str, int | float]] = {
    PacketType.JOYSTICK: {"axis_a": 512, "axis_b": 512, "axis_c": 512, "axis_d": 512},
    PacketType.OMEGA: {"vx": 512, "vy": 512, "vz": 512},
    PacketType.CINPUTS: {f"servo{i}": 2048 for i in range(1, 9)},
    PacketType.SIMCTL: {"command": 1},
    PacketType.IMAGE: {"width": 1, "height": 1, "encoding": 1, "frag_count": 1},
}


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6f}".rstrip("0").rstrip(".") if value != int(value) else f"{value:g}"
    return str(value)


def format_packet(packet: Packet) -> str:
    """One line: TYPE name=value unit ..., timestamp in ticks and seconds."""
    units = packet.units()
    parts = [packet.TYPE.name]
    if isinstance(packet, Waypoints):
        parts.append(f"count={len(packet.waypoints)}")
        for wp in packet.waypoints:
            parts.append(
                f"[id={wp.id} x={_fmt(wp.x_m)} y={_fmt(wp.y_m)} z={_fmt(wp.z_m)} m "
                f"yaw={_fmt(wp.yaw_rad)} rad hold={_fmt(wp.hold_s)} s]"
            )
    else:
        for name, value in packet.fields().items():
            if name in ("timestamp", "payload"):
                continue
            unit = units.get(name, "")
            shown = f"{name}={_fmt(value)}"
            if unit and unit not in ("count", "bitmap", "flag") and not unit[0].isdigit():
                shown += f" {unit}"
            parts.append(shown)
    if isinstance(packet, ImageFragment):
        parts.append(f"payload={len(packet.payload)} B")
    ts = packet.timestamp  # type: ignore[attr-defined]
    parts.append(f"timestamp={ts} ({ts * TICK_NS / 1e9:.4f} s)")
    return " ".join(parts)


def packet_to_json(packet: Packet) -> dict[str, Any]:
    """A JSON-ready dict: type, type id, fields in physical units, units."""
    out: dict[str, Any] = {"type": packet.TYPE.name, "type_id": int(packet.TYPE)}
    if isinstance(packet, Waypoints):
        out["fields"] = {
            "waypoints": [
                {f.name: getattr(wp, f.name) for f in dc_fields(wp)} for wp in packet.waypoints
            ],
            "timestamp": packet.timestamp,
        }
    else:
        values = packet.fields()
        if isinstance(packet, ImageFragment):
            values["payload"] = len(packet.payload)
        out["fields"] = values
    out["units"] = packet.units()
    return out


def _canonical(cls: type[Packet], key: str) -> str:
    names = [spec.name for spec in cls.WIRE]
    if cls is ImageFragment:
        names.append("payload")
    if cls is Waypoints:
        names = ["wp", "timestamp"]
    low = key.strip().lower()
    if low in names:
        return low
    for name in names:
        for suffix in _UNIT_SUFFIXES:
            if name.endswith(suffix) and name[: -len(suffix)] == low:
                return name
    raise PacketError(
        "out_of_range", f"{cls.TYPE.name} has no field {key!r}; fields: {', '.join(names)}"
    )


def _number(text: str, name: str) -> float:
    try:
        value = (
            float(int(text, 0)) if text.strip().lower().startswith(("0x", "0b")) else float(text)
        )
    except ValueError:
        raise PacketError("out_of_range", f"field {name} needs a number, got {text!r}") from None
    if not math.isfinite(value):
        raise PacketError("out_of_range", f"field {name} needs a finite number, got {text!r}")
    return value


def build_packet(
    type_name: str | int,
    assignments: list[str] | dict[str, str],
    timestamp_ticks: int | None = None,
) -> Packet:
    """A packet from `name=value` texts in physical units; missing fields are neutral.

    WAYPOINTS takes `wp=ID,X,Y,Z,YAW,HOLD` once per waypoint; IMAGE takes
    `payload=HEX`. Raises PacketError for unknown fields and bad values.
    """
    cls = packet_class(type_name)
    pairs: list[tuple[str, str]] = []
    if isinstance(assignments, dict):
        pairs = list(assignments.items())
    else:
        for text in assignments:
            key, sep, value = text.partition("=")
            if not sep:
                raise PacketError("out_of_range", f"expected FIELD=VALUE, got {text!r}")
            pairs.append((key, value))
    values: dict[str, Any] = dict(_NEUTRAL.get(cls.TYPE, {}))
    waypoints: list[Waypoint] = []
    given: set[str] = set()
    for key, text in pairs:
        name = _canonical(cls, key)
        if name != "wp":  # the one field that repeats: a waypoint each
            if name in given:
                raise PacketError("out_of_range", f"{cls.TYPE.name} {name} is given twice")
            given.add(name)
        if name == "wp":
            parts = text.split(",")
            if len(parts) != 6:
                raise PacketError("out_of_range", f"wp needs ID,X,Y,Z,YAW,HOLD, got {text!r}")
            nums = [_number(p, "wp") for p in parts]
            waypoints.append(Waypoint(int(nums[0]), *nums[1:]))
        elif name == "payload":
            try:
                values[name] = bytes.fromhex(text)
            except ValueError:
                raise PacketError("out_of_range", f"payload needs hex, got {text!r}") from None
        else:
            values[name] = _number(text, name)
    if timestamp_ticks is not None and "timestamp" not in values:
        values["timestamp"] = timestamp_ticks % (1 << cls.WIDTH)
    ts = int(values.pop("timestamp", 0))
    if cls is Waypoints:
        packet: Packet = Waypoints(tuple(waypoints), ts)
    elif cls is ImageFragment:
        ints = {k: int(v) for k, v in values.items() if k != "payload"}
        packet = ImageFragment(
            camera=ints.get("camera", 0),
            frame_seq=ints.get("frame_seq", 0),
            width=ints["width"],
            height=ints["height"],
            encoding=ints["encoding"],
            frag_index=ints.get("frag_index", 0),
            frag_count=ints["frag_count"],
            offset=ints.get("offset", 0),
            timestamp=ts,
            payload=values.get("payload", b""),
        )
    else:
        assert issubclass(cls, FixedPacket)
        args: list[float] = []
        for spec in cls.WIRE:
            if spec.name == "timestamp":
                args.append(ts)
                continue
            number = float(values.get(spec.name, 0))
            if not spec.per_unit:
                if number != int(number):
                    raise PacketError(
                        "out_of_range", f"{spec.name} is a whole count, got {number:g}"
                    )
                args.append(int(number))
                continue
            args.append(number)
        packet = cls(*args)
    packet.pack()  # validates ranges now, with the field's name in the message
    return packet
