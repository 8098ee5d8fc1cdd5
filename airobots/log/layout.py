"""The log's channel layout: topic names, frames, directions. docs/log-layout.md explains it."""

from __future__ import annotations

from airobots.codecs import CAMERA_NAMES, PacketType
from airobots.codecs.facts import IN, OUT, PACKET_FACTS

DIRECTIONS = (IN, OUT)
UNKNOWN_TYPE = "UNKNOWN"  # a datagram whose framing names no packet type

# where a packet type travels when nobody says (listening, imports)
NOMINAL_DIRECTION: dict[PacketType, str] = {t: f.direction for t, f in PACKET_FACTS.items()}

WORLD_FRAME = "world"  # z-up: x north, y west, z up (the simulator's NWU)
BODY_FRAME = "base_link"  # FLU at the vehicle's centre of mass
EE_FRAME = "end_effector"  # FLU axes at the delta manipulator's end-effector

TOPIC_VEHICLE_POSE = "/vehicle/pose"
TOPIC_EE_POSE = "/end_effector/pose"
TOPIC_TF = "/tf"
TOPIC_WAYPOINTS = "/waypoints"
TOPIC_PLANNED_PATH = "/planned_path"
TOPIC_STATION_PLAN = "/station/plan"  # the ground station's WAYPOINTS (direction in): its path
TOPIC_EVENTS = "/events"
TOPIC_SCENE = "/scene"  # foxglove.SceneUpdate: boxes, planned and flown paths, waypoints
RAW_PREFIX = "/raw/"
DECODED_PREFIX = "/airobots/"
METADATA_NAME = "airobots"


def raw_topic(direction: str, type_name: str) -> str:
    """'/raw/in/WRENCH': the exact datagrams of one type and direction."""
    return f"{RAW_PREFIX}{direction}/{type_name}"


def decoded_topic(ptype: PacketType) -> str:
    """'/airobots/WRENCH': the decoded packets of one type, physical units."""
    return f"{DECODED_PREFIX}{ptype.name}"


def camera_name(camera: int) -> str:
    """'left', 'right', 'operator', or 'camN' for other ids."""
    return CAMERA_NAMES.get(camera, f"cam{camera}")


def camera_topic(camera: int) -> str:
    """'/camera/left/image'."""
    return f"/camera/{camera_name(camera)}/image"


def camera_frame(camera: int) -> str:
    """frame_id of a camera's images."""
    return f"camera_{camera_name(camera)}"


def parse_raw_topic(topic: str) -> tuple[str, str] | None:
    """(direction, type name) of a raw topic, else None."""
    if not topic.startswith(RAW_PREFIX):
        return None
    parts = topic[len(RAW_PREFIX) :].split("/")
    if len(parts) != 2 or parts[0] not in DIRECTIONS:
        return None
    return parts[0], parts[1]


def is_bulk_topic(topic: str) -> bool:
    """Camera frames and raw IMAGE fragments: the recorder keeps them in chunks of their own
    (`McapSink.add_channel(bulk=True)`), so readers of the telemetry skip them unread."""
    if topic.startswith("/camera/"):
        return True
    parsed = parse_raw_topic(topic)
    return parsed is not None and parsed[1] == PacketType.IMAGE.name
