"""Messages the recorder derives from the datagrams: the z-up poses and transforms of
the vehicle and the end-effector, the released waypoints as a path, /events records,
and camera frames encoded as Foxglove images (raw, PNG or JPEG).

Bodies are hand-encoded protobuf (`airobots.log.wire_pb`) on the hot paths; the field
order of the images is the one `airobots.log.flight` reads back.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from airobots.codecs import Frame, Waypoints
from airobots.errors import LogError
from airobots.log import layout, wire_pb
from airobots.models.frames import ee_pose_flu, pose_zup_from_ned

# foxglove.RawImage width, height and step are fixed32 fields (2, 3, 5)
_RAW_IMAGE_SIZE = struct.Struct("<BIBI")
_RAW_IMAGE_STEP = struct.Struct("<BI")


class Message(NamedTuple):
    """A message to write beside a datagram."""

    topic: str
    schema: str  # schema name
    data: bytes  # serialized body


def vehicle_pose_messages(times: Sequence[int], rec: np.ndarray) -> list[list[Message]]:
    """Per POSE record (NED, ZYX): its /vehicle/pose and /tf messages in the z-up world."""
    pos, quat = pose_zup_from_ned(
        rec["x_m"], rec["y_m"], rec["z_m"], rec["roll_rad"], rec["pitch_rad"], rec["yaw_rad"]
    )
    poses = wire_pb.poses_in_frame(list(times), layout.WORLD_FRAME, pos, quat)
    tfs = wire_pb.frame_transforms(list(times), layout.WORLD_FRAME, layout.BODY_FRAME, pos, quat)
    return [
        [
            Message(layout.TOPIC_VEHICLE_POSE, "foxglove.PoseInFrame", p),
            Message(layout.TOPIC_TF, "foxglove.FrameTransform", tf),
        ]
        for p, tf in zip(poses, tfs, strict=True)
    ]


def ee_pose_messages(
    times: Sequence[int], rec: np.ndarray, base_offset_flu_m: tuple[float, float, float]
) -> list[list[Message]]:
    """Per MSTATE record: the end-effector's pose and /tf in base_link (FLU, m)."""
    pos, quat = ee_pose_flu(
        rec["px_m"], rec["py_m"], rec["pz_m"], rec["yaw_rad"], base_offset_flu_m
    )
    poses = wire_pb.poses_in_frame(list(times), layout.BODY_FRAME, pos, quat)
    tfs = wire_pb.frame_transforms(list(times), layout.BODY_FRAME, layout.EE_FRAME, pos, quat)
    return [
        [
            Message(layout.TOPIC_EE_POSE, "foxglove.PoseInFrame", p),
            Message(layout.TOPIC_TF, "foxglove.FrameTransform", tf),
        ]
        for p, tf in zip(poses, tfs, strict=True)
    ]


def event_message(time_ns: int, level: int, name: str, text: str) -> Message:
    """A foxglove.Log record for /events (level 1 debug .. 4 error)."""
    body = (
        wire_pb.timestamp_field(1, time_ns)
        + b"\x10"
        + wire_pb.varint(level)
        + wire_pb.length_delimited(3, text.encode())
        + wire_pb.length_delimited(4, name.encode())
    )
    return Message(layout.TOPIC_EVENTS, "foxglove.Log", body)


def image_message(frame: Frame, time_ns: int, fmt: str, jpeg_quality: int) -> Message:
    """A reassembled camera frame as foxglove.RawImage (`fmt` 'raw') or CompressedImage."""
    topic = layout.camera_topic(frame.camera)
    frame_id = layout.camera_frame(frame.camera)
    stamp = wire_pb.timestamp_field(1, time_ns)
    if fmt == "raw":
        body = (
            stamp
            + _RAW_IMAGE_SIZE.pack(0x15, frame.width, 0x1D, frame.height)
            + wire_pb.length_delimited(4, b"rgba8")
            + _RAW_IMAGE_STEP.pack(0x2D, frame.width * 4)
            + wire_pb.length_delimited(6, frame.data)
            + wire_pb.length_delimited(7, frame_id.encode())
        )
        return Message(topic, "foxglove.RawImage", body)
    import cv2

    rgba = np.frombuffer(frame.data, dtype=np.uint8).reshape(frame.height, frame.width, 4)
    if fmt == "png":
        ok, enc = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
    else:
        ok, enc = cv2.imencode(
            ".jpg",
            cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGR),
            [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality],
        )
    if not ok:
        raise LogError(f"OpenCV could not encode a {frame.width}x{frame.height} frame as {fmt}")
    body = (
        stamp
        + wire_pb.length_delimited(2, enc.tobytes())
        + wire_pb.length_delimited(3, fmt.encode())
        + wire_pb.length_delimited(4, frame_id.encode())
    )
    return Message(topic.replace("/image", "/image/compressed"), "foxglove.CompressedImage", body)


def waypoint_poses_message(
    packet: Waypoints, time_ns: int, start_ned: tuple[float, float, float] | None
) -> bytes:
    """foxglove.PosesInFrame through the released waypoints in the z-up world,
    starting from `start_ned` (the vehicle's last position) when given."""
    from foxglove_schemas_protobuf.PosesInFrame_pb2 import PosesInFrame

    msg = PosesInFrame(frame_id=layout.WORLD_FRAME)
    msg.timestamp.FromNanoseconds(time_ns)
    points = [(w.x_m, w.y_m, w.z_m, w.yaw_rad) for w in packet.waypoints]
    if start_ned is not None and points:
        points.insert(0, (*start_ned, points[0][3]))
    if points:
        arr = np.array(points, dtype=np.float64)
        zeros = np.zeros(len(arr))
        pos, quat = pose_zup_from_ned(arr[:, 0], arr[:, 1], arr[:, 2], zeros, zeros, arr[:, 3])
        for p, q in zip(pos.tolist(), quat.tolist(), strict=True):
            pose = msg.poses.add()
            pose.position.x, pose.position.y, pose.position.z = p
            pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
    return msg.SerializeToString()
